"""Sphinx configuration of the fenics_fiber documentation (MyST markdown): `make docs` builds
it into out/docs/html with warnings as errors."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from sphinx_gallery.sorting import FileNameSortKey  # noqa: E402

from fenics_fiber.version import __version__  # noqa: E402

project = "fenics_fiber"
author = "the fenics_fiber developers"
copyright = "2026, the fenics_fiber developers"
release = version = __version__
extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon",
              "sphinx_gallery.gen_gallery"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}   # the gallery writes rst
exclude_patterns = ["_build", "figures/**/README*"]
myst_heading_anchors = 3
autodoc_member_order = "bysource"
autodoc_typehints = "description"
html_theme = "sphinx_rtd_theme"
html_title = f"fenics_fiber {version}"

# the literate demos (demos/demo_*.py) run at every build, their output and figures shown
sphinx_gallery_conf = {
    "examples_dirs": "../demos",
    "gallery_dirs": "demos",            # generated: docs/demos/ (not under version control)
    "filename_pattern": r"/demo_",
    "ignore_pattern": r"render_",
    "abort_on_example_error": True,
    "download_all_examples": False,
    "plot_gallery": "True",
    "within_subsection_order": FileNameSortKey,
}
