"""The import graph runs one way (docs/architecture.md): each package imports only the layers below it,
counting the imports inside functions too."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "saccl"

#: Layers, bottom first. A module may import its own layer and every layer below; nothing above.
LAYERS = (
    ("base", {"saccl", "saccl.config", "saccl.safeio", "saccl.paths", "saccl.provenance"}),
    ("sim", {"saccl.sim"}),
    ("estimation", {"saccl.estimation"}),
    ("task", {"saccl.task"}),
    ("review", {"saccl.review"}),
    ("agents", {"saccl.agents"}),
    ("evaluation", {"saccl.evaluation"}),
    ("training", {"saccl.training"}),
    ("experiments", {"saccl.experiments"}),
)
#: Layers that do not depend on each other although one sits above the other in LAYERS.
INDEPENDENT = {("agents", "sim"), ("agents", "estimation"), ("agents", "task"), ("agents", "review")}


def layer_of(module: str) -> int:
    for i, (_, names) in enumerate(LAYERS):
        for name in sorted(names, key=len, reverse=True):
            if module == name or (name != "saccl" and module.startswith(name + ".")):
                return i
    if module.count(".") == 1:  # saccl.<base module>
        return 0
    raise KeyError(module)


def saccl_imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "saccl"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "saccl":
            if node.module == "saccl":  # from saccl import paths
                found |= {f"saccl.{a.name}" for a in node.names}
            else:
                found.add(node.module)
    return found


def module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = sorted(PKG.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_a_module_imports_only_its_own_layer_and_the_ones_below(path):
    me = layer_of(module_name(path))
    bad = []
    for imported in saccl_imports(path):
        other = layer_of(imported)
        pair = (LAYERS[me][0], LAYERS[other][0])
        if other > me or pair in INDEPENDENT:
            bad.append(f"{imported} ({LAYERS[other][0]})")
    assert not bad, f"{module_name(path)} ({LAYERS[me][0]}) imports {bad}"


def test_the_checker_sees_lazy_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    from saccl.training import train\n    import saccl.sim.world\n")
    assert saccl_imports(f) == {"saccl.training", "saccl.sim.world"}
    assert (
        layer_of("saccl.training.loop") > layer_of("saccl.evaluation.protocol") > layer_of("saccl.task.env")
    )


def import_graph() -> dict[str, set[str]]:
    """module -> the saccl modules it imports (lazy ones too; ``from pkg import sub`` counts as ``pkg.sub``)."""
    names = {module_name(p) for p in MODULES}
    graph: dict[str, set[str]] = {}
    for path in MODULES:
        me = module_name(path)
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name in names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "saccl":
                subs = {f"{node.module}.{a.name}" for a in node.names} & names
                found |= subs or ({node.module} & names)
        graph[me] = found - {me}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


#: A package's ``__init__`` re-exports its modules, and a module may import the package's public names:
#: Python resolves that order at import, so it is not counted as a cycle.
def _without_package_inits(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    packages = {m for m in graph if any(o.startswith(m + ".") for o in graph)}
    return {m: {o for o in deps if o not in packages} for m, deps in graph.items() if m not in packages}


def test_no_import_cycles_between_modules_lazy_imports_included():
    found = cycles(_without_package_inits(import_graph()))
    assert not found, f"import cycles: {found}"


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
