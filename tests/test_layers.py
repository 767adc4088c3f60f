"""The packages' one-way dependency order (docs/ARCHITECTURE.md, "Layers"), read from the source.

Every ``import`` of every module of ``replay``, ``schemes``, ``importers`` and ``reports`` is
read with :mod:`ast` — module level, inside functions and under ``TYPE_CHECKING`` alike — and
checked against three rules:

1. a module imports only modules of its own layer or of the layers that layer may use;
2. no two modules import each other, directly or through others (no cycles);
3. a project import inside a function carries a ``# lazy: why`` comment on its line or the line
   above (a heavy optional dependency is a reason; a cycle is not, rule 2 forbids it).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("replay", "schemes", "importers", "reports")

# layer -> the layers it may import (besides itself); the order of docs/ARCHITECTURE.md
ALLOWED: dict[str, frozenset[str]] = {
    "foundation": frozenset(),
    "session": frozenset({"foundation"}),
    "models": frozenset({"foundation"}),
    "schemes": frozenset({"foundation", "session", "models"}),
    "importers": frozenset({"foundation", "session"}),
    "report_parameters": frozenset({"foundation", "session"}),
    "config": frozenset(
        {"foundation", "session", "models", "schemes", "importers", "report_parameters"}
    ),
    "storage": frozenset({"foundation", "models"}),
    "results": frozenset({"foundation", "session", "storage", "config"}),
    "analysis": frozenset({"foundation", "session", "report_parameters", "config", "results"}),
    "presentation": frozenset(
        {"foundation", "session", "report_parameters", "config", "results", "analysis"}
    ),
    "application": frozenset(
        {
            "foundation",
            "session",
            "models",
            "schemes",
            "importers",
            "report_parameters",
            "config",
            "storage",
            "results",
            "analysis",
            "presentation",
        }
    ),
}

# (module or package prefix, layer); the longest matching prefix wins
LAYERS: tuple[tuple[str, str], ...] = (
    ("replay", "foundation"),  # the package itself (an empty __init__)
    ("replay.errors", "foundation"),
    ("replay.params", "foundation"),
    ("replay.atomic", "foundation"),
    ("replay.progress", "foundation"),
    ("replay.palette", "foundation"),
    ("replay.decimate", "foundation"),
    ("replay.isolation", "foundation"),
    ("importers.units", "foundation"),
    ("reports", "foundation"),  # the package itself (an empty __init__)
    ("importers.schema", "session"),
    ("schemes", "schemes"),
    ("schemes.models", "models"),
    ("replay.storage", "storage"),
    ("replay.results", "results"),
    ("importers", "importers"),
    ("reports.turns", "report_parameters"),
    ("reports.metrics_config", "report_parameters"),
    ("reports.metrics", "analysis"),
    ("reports.analysis", "analysis"),
    ("reports.conflict", "analysis"),
    ("reports.headroom", "analysis"),
    ("reports.response", "analysis"),
    ("reports.seat_checks", "analysis"),
    ("replay.config", "config"),
    ("reports.html", "presentation"),
    ("reports.html_blocks", "presentation"),
    ("reports.report_view", "presentation"),
    ("reports.seat_checks_html", "presentation"),
    ("replay.cli", "application"),
    ("replay.commands", "application"),
    ("replay.pipeline", "application"),
    ("replay.ui", "application"),
    ("replay.rerun_log", "application"),
    ("replay.rerun_plan", "presentation"),
    ("replay.rerun_viewer", "application"),
    ("reports.nightly", "application"),
    ("replay.param_space", "application"),
    ("replay.sweep", "application"),
    ("replay.tune", "application"),
    ("replay.cluster", "application"),
    ("reports.sweep_html", "presentation"),
)


@dataclass(frozen=True)
class ProjectImport:
    """One import of a project module found in the source."""

    module: str
    target: str
    line: int
    in_function: bool
    commented: bool


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            out[_module_name(path)] = path
    return out


MODULES = _modules()


def layer_of(module: str) -> str:
    """The layer of a project module (the longest matching prefix of :data:`LAYERS`)."""
    best = ""
    layer = ""
    for prefix, name in LAYERS:
        if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > len(best):
            best, layer = prefix, name
    if not layer:
        raise AssertionError(f"module {module} has no layer: add it to LAYERS")
    return layer


def _resolve(name: str) -> str | None:
    """The project module ``name`` refers to, or None for a third-party one."""
    if name.split(".")[0] not in PACKAGES:
        return None
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


class _Visitor(ast.NodeVisitor):
    def __init__(self, module: str, lines: list[str]) -> None:
        self.module = module
        self.lines = lines
        self.depth = 0
        self.found: list[ProjectImport] = []

    def _function(self, node: ast.AST) -> None:
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function  # noqa: N815

    def _commented(self, line: int) -> bool:
        if "# lazy:" in self.lines[line - 1]:
            return True
        # the comment block directly above the import
        i = line - 2
        while i >= 0 and self.lines[i].strip().startswith("#"):
            if self.lines[i].strip().startswith("# lazy:"):
                return True
            i -= 1
        return False

    def _add(self, target: str | None, node: ast.stmt) -> None:
        if target is None or target == self.module:
            return
        self.found.append(
            ProjectImport(
                self.module, target, node.lineno, self.depth > 0, self._commented(node.lineno)
            )
        )

    def visit_Import(self, node: ast.Import) -> None:  # noqa: N802
        for alias in node.names:
            self._add(_resolve(alias.name), node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:  # noqa: N802
        if node.level:
            base = self.module.split(".")
            is_package = MODULES[self.module].name == "__init__.py"
            base = base[: len(base) - node.level + (1 if is_package else 0)]
            name = ".".join([*base, node.module] if node.module else base)
        else:
            name = node.module or ""
        for alias in node.names:
            # ``from package import submodule`` imports the submodule
            full = f"{name}.{alias.name}"
            self._add(_resolve(full) if full in MODULES else _resolve(name), node)


def _imports() -> list[ProjectImport]:
    out = []
    for module, path in MODULES.items():
        text = path.read_text(encoding="utf-8")
        visitor = _Visitor(module, text.splitlines())
        visitor.visit(ast.parse(text, str(path)))
        out.extend(visitor.found)
    return out


IMPORTS = _imports()


def test_every_module_has_a_layer() -> None:
    missing = []
    for module in MODULES:
        try:
            layer_of(module)
        except AssertionError as exc:
            missing.append(str(exc))
    assert not missing, "\n".join(missing)


def test_the_scan_sees_imports_at_every_depth() -> None:
    # the scanner itself: it finds a known module-level import and a known function-level one
    pairs = {(i.module, i.target, i.in_function) for i in IMPORTS}
    assert ("replay.params", "replay.errors", False) in pairs
    assert any(i.in_function for i in IMPORTS)


def test_imports_follow_the_layer_order() -> None:
    wrong = [
        f"{i.module} ({layer_of(i.module)}) imports {i.target} ({layer_of(i.target)}) "
        f"at line {i.line}"
        for i in IMPORTS
        if layer_of(i.target) != layer_of(i.module)
        and layer_of(i.target) not in ALLOWED[layer_of(i.module)]
    ]
    assert not wrong, "imports against the layer order:\n" + "\n".join(wrong)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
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
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles() -> None:
    edges: dict[str, set[str]] = {}
    for i in IMPORTS:
        edges.setdefault(i.module, set()).add(i.target)
    cycles = _cycles(edges)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


@pytest.mark.parametrize("package", PACKAGES)
def test_function_level_imports_say_why(package: str) -> None:
    silent = [
        f"{i.module}:{i.line} imports {i.target} inside a function without a '# lazy:' comment"
        for i in IMPORTS
        if i.in_function and not i.commented and i.module.split(".")[0] == package
    ]
    assert not silent, "\n".join(silent)


def _third_party_imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names


def test_only_the_emitter_imports_the_rerun_sdk() -> None:
    users = sorted(m for m, path in MODULES.items() if "rerun" in _third_party_imports(path))
    assert users == ["replay.rerun_log"], users
