"""The import graph of the tree: imports run one way (simgen <- train <- lab), simgen.core
imports nothing of simgen outside it, no package has a circle, and only CLI modules import CLI
modules.

Imports are read with ``ast`` from the source, at any depth (a function's lazy import is a
dependency too). An import names the module it loads: ``from simgen.corrupt import settings``
is an edge to ``simgen.corrupt.settings`` when that is a module, else to ``simgen.corrupt``.
Importing a module of another package runs that package's ``__init__`` first, so such an edge
brings edges to those packages too (``simgen.core.checks.gate -> simgen.corrupt.settings``
also runs ``simgen/corrupt/__init__.py`` and whatever it imports).

Imports under ``if TYPE_CHECKING:`` load nothing at run time, so the layer test ignores them;
the circle tests count them (:data:`TYPED_GRAPH`): a circle of annotations is still two
modules a reader must understand together.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("simgen", "train", "lab")
#: The layers: a package may import only those at or below its own.
LAYER = {"simgen": 0, "train": 1, "lab": 2}
#: Modules that are command lines (``simgen.cli`` dispatches to them).
CLI_MODULES = {"simgen.cli", "simgen.__main__", "simgen.cli_reference", "simgen.render.cli",
               "simgen.corrupt.cli", "simgen.harbour.cli", "train.cli", "train.__main__"}


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The tree's module an import of ``name`` loads (None: outside the tree)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str, type_only: bool = False) -> set[str]:
    """The tree's modules that ``module`` imports, anywhere in its source; with
    ``type_only``, the imports under ``if TYPE_CHECKING:`` too."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    # Imports under ``if TYPE_CHECKING:`` are for annotations only: nothing loads them.
    typing_only = set() if type_only else {
        id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
        and ast.unparse(block.test).endswith("TYPE_CHECKING")
        for stmt in block.body for n in ast.walk(stmt)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            target = _resolve(name)
            if target is not None and target != module:
                found.add(target)
                found |= _packages_run(module, target)
    return found


def _packages_run(module: str, target: str) -> set[str]:
    """The packages whose ``__init__`` importing ``target`` from ``module`` runs: the
    target's enclosing packages, but for those ``module`` is inside (already running)."""
    parts = target.split(".")
    outer = {".".join(parts[:k]) for k in range(1, len(parts))}
    return {p for p in outer if p in MODULES and p != module
            and not (module == p or module.startswith(p + "."))}


#: What each module loads at run time.
GRAPH = {module: imports_of(module) for module in MODULES}
#: What each module names, its type-only imports included.
TYPED_GRAPH = {module: imports_of(module, type_only=True) for module in MODULES}


def test_the_graph_sees_known_edges():
    # Guards the parser itself: a test of an empty graph would pass whatever the tree does.
    assert "simgen.core.job" in GRAPH["simgen.render.dataset"]
    assert "simgen.core.job" in GRAPH["simgen.corrupt.dataset"]
    assert "simgen.render.shard" in GRAPH["simgen.export_hf"]  # a lazy import counts
    assert "train.config" in GRAPH["lab.scale"] or "train.config" in set().union(
        *(GRAPH[m] for m in MODULES if m.startswith("lab.")))


def test_the_typed_graph_sees_type_only_imports():
    # lab.tables annotates with RunResult, imported under ``if TYPE_CHECKING:`` only.
    assert "lab.result" in TYPED_GRAPH["lab.tables"]
    assert "lab.result" not in GRAPH["lab.tables"]
    assert all(GRAPH[m] <= TYPED_GRAPH[m] for m in MODULES)


def test_no_import_runs_up():
    """simgen imports neither train nor lab; train does not import lab."""
    up = sorted(
        f"{module} -> {target}"
        for module, targets in GRAPH.items() for target in targets
        if LAYER[target.split(".")[0]] > LAYER[module.split(".")[0]]
        and module not in CLI_MODULES  # simgen.cli names train.cli and lab.* as strings only
    )
    assert up == []


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_package_inits():
    # Importing simgen.corrupt.settings from outside runs simgen/corrupt/__init__.py.
    assert _packages_run("simgen.core.checks.gate", "simgen.corrupt.settings") == {
        "simgen.corrupt"}
    assert _packages_run("simgen.corrupt.dataset", "simgen.corrupt.settings") == set()
    assert "simgen.corrupt" in GRAPH["train.data"] or "simgen.render" in GRAPH["lab.workspace"]


def test_core_imports_nothing_outside_core():
    """simgen.core is the contract every command builds on: it imports no command."""
    wrong = sorted(f"{module} -> {target}" for module, targets in GRAPH.items()
                   if module.startswith("simgen.core") for target in targets
                   if not target.startswith("simgen.core") and target != "simgen")
    assert wrong == []


def test_no_circle_inside_simgen():
    simgen = {m: {t for t in targets if t.startswith("simgen")}
              for m, targets in TYPED_GRAPH.items() if m.startswith("simgen")}
    assert _cycles(simgen) == []


def test_no_circle_inside_train_or_lab():
    for package in ("train", "lab"):
        graph = {m: {t for t in targets if t.startswith(package)}
                 for m, targets in TYPED_GRAPH.items() if m.startswith(package)}
        assert _cycles(graph) == [], package


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_only_command_lines_import_command_lines():
    wrong = sorted(f"{module} -> {target}" for module, targets in GRAPH.items()
                   for target in targets if target in CLI_MODULES and module not in CLI_MODULES
                   and not module.startswith("lab."))
    assert wrong == []


def _is_flag(node: ast.AST | None) -> bool:
    if isinstance(node, ast.Tuple) and node.elts:
        node = node.elts[0]
    return isinstance(node, ast.Constant) and isinstance(node.value, str) \
        and node.value.startswith("--")


def test_no_hand_flag_table():
    """Flags derive from the settings' fields: no module keeps a dict of field <-> flag (the
    flags several commands share are declared once, in ``simgen.core.flags.SHARED_FLAGS``)."""
    tables = []
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Dict) and any(map(_is_flag, [*node.keys, *node.values])):
                tables.append(f"{module}:{node.lineno}")
    assert tables == ["simgen.core.flags:" + str(_shared_line())]


def _shared_line() -> int:
    tree = ast.parse(MODULES["simgen.core.flags"].read_text())
    return next(node.value.lineno for node in ast.walk(tree) if isinstance(node, ast.AnnAssign)
                and getattr(node.target, "id", "") == "SHARED_FLAGS")
