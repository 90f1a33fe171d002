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


MAX_FILE_LINES = 500


def test_no_module_over_500_lines():
    long = [f"{name}: {len(path.read_text().splitlines())}" for name, path, _ in modules()
            if len(path.read_text().splitlines()) > MAX_FILE_LINES]
    assert not long


def _chain(node) -> list[str]:
    """The names along an attribute chain: cont.x.array -> ["cont", "x", "array"]."""
    names = []
    while isinstance(node, (ast.Attribute, ast.Subscript)):
        if isinstance(node, ast.Attribute):
            names.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        names.append(node.id)
    return names[::-1]


def _writes_into_a_continuation(tree) -> list[int]:
    """Lines that assign a Continuation's iterate or load, or append to its states, from
    outside it: targets `<...cont...>.x.array[...]`, `<...cont...>.problem.lam`,
    `<...cont...>.states` and calls `<...cont...>.states.append(...)` (a name or attribute
    `cont` on the chain)."""
    lines = []
    for node in ast.walk(tree):
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, ast.AugAssign) else []
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            targets = [node.func] if node.func.attr in ("append", "extend") else []
        for t in targets:
            chain = _chain(t)
            if "cont" not in chain[:-2] and "cont" not in chain[:1]:
                continue
            tail = chain[chain.index("cont") + 1:]
            if tail[:2] in (["x", "array"], ["problem", "lam"]) or tail[:1] == ["states"]:
                lines.append(node.lineno)
    return lines


def test_no_write_into_a_continuation_from_outside_the_solver():
    hits = [f"{name}:{line}" for name, path, tree in modules()
            if not name.startswith("fenics_fiber.solver.")
            for line in _writes_into_a_continuation(tree)]
    assert not hits


def test_the_write_check_sees_a_write():
    tree = ast.parse("cont.x.array[:] = 0\nprog.cont.problem.lam = 1\ncont.states.append(s)\n"
                     "w.x.array[:] = 0\n")
    assert _writes_into_a_continuation(tree) == [1, 2, 3]


def test_one_exception_base():
    """Every exception the package defines derives from FenicsFiberError, except a signal
    (Terminated) and the solver's own outcome (ContinuationError: a load that cannot be
    passed, recorded in the results and reported as exit 3, not an input error) and the
    stop of a Newton solve (StoppedSolve and its kinds NonFiniteResidual, LeftPath and
    AtRoundOff: caught where the solve is started, never outside the solver)."""
    import inspect

    import fenics_fiber as ff
    outside = {"Terminated", "ContinuationError", "StoppedSolve", "NonFiniteResidual",
               "LeftPath", "AtRoundOff"}
    found = []
    for name, _, tree in modules():
        module = __import__(name, fromlist=["_"])
        for node in tree.body:
            cls = getattr(module, node.name, None) if isinstance(node, ast.ClassDef) else None
            if inspect.isclass(cls) and issubclass(cls, BaseException):
                found.append(cls)
    assert len(found) >= 10
    assert {c.__name__ for c in found if not issubclass(c, ff.FenicsFiberError)} == outside


def test_every_public_name_has_a_docstring():
    import fenics_fiber as ff
    assert ff.__all__ and all(getattr(ff, n).__doc__ for n in ff.__all__ if n != "__version__")
