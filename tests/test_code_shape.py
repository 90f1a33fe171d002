"""The shape the code keeps: short functions, docstrings on the public API, no import cycle,
no reference to a file outside the repository."""
import ast
import re

import networkx as nx
from conftest import ROOT

PACKAGE = ROOT / "fenics_fiber"
MAX_LINES = 60


def modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        yield name, path, ast.parse(path.read_text())


def test_no_function_over_60_lines():
    long = [f"{name}.{node.name}: {node.end_lineno - node.lineno + 1}"
            for name, _, tree in modules() for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_LINES]
    assert not long


def test_every_public_function_and_class_has_a_docstring():
    missing = []
    for name, _, tree in modules():
        scopes = [(tree, "")] + [(n, n.name + ".") for n in tree.body
                                 if isinstance(n, ast.ClassDef)]
        for scope, prefix in scopes:
            for node in scope.body:
                if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and \
                        not node.name.startswith("_") and ast.get_docstring(node) is None:
                    missing.append(f"{name}.{prefix}{node.name}")
    assert not missing


def _imports(name, tree):
    package = name.rsplit(".", 1)[0] if not (PACKAGE / (name.replace(".", "/").removeprefix(
        "fenics_fiber/") + "/__init__.py")).exists() else name
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                yield target, f"{target}.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, alias.name


def test_no_import_cycle():
    names = {name for name, _, _ in modules()}
    graph = nx.DiGraph()
    for name, _, tree in modules():
        graph.add_node(name)
        for target, member in _imports(name, tree):
            dep = member if member in names else target
            if dep in names and dep != name:
                graph.add_edge(name, dep)
    cycles = list(nx.simple_cycles(graph))
    assert not cycles, cycles[:5]


def test_no_reference_to_files_outside_the_repository():
    outside = re.compile(r"DESIGN\.md|\.\./shared|/work/|ISSUE|issue \d")
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in list(PACKAGE.rglob("*.py"))
            + list((ROOT / "tests").rglob("*.py")) + list((ROOT / "docs").glob("*.md"))
            for i, line in enumerate(p.read_text().splitlines(), 1)
            if outside.search(line) and p.name != "test_code_shape.py"]
    assert not hits, hits
