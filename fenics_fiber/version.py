"""The package version (one place: the package, results files and `--version`)."""
__version__ = "0.1.0"
