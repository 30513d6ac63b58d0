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
    ("deploy", {"saccl.deploy"}),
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


# ---------------------------------------------------------------------------------------------- dependencies
#: Where a distribution's import name differs from its name in pyproject.toml.
IMPORT_NAMES = {"rerun-sdk": "rerun", "pyyaml": "yaml"}
#: Modules that come with a base dependency, by its name in pyproject.toml.
INDIRECT = {"pyarrow": "rerun-sdk", "typing_extensions": "pydantic"}
#: Modules of an extra: imported lazily, behind an ImportError that names the extra.
EXTRAS = {"ray": "ray", "onnxruntime": "deploy", "onnx": "export", "onnxscript": "export"}


def _base_dependencies() -> set[str]:
    import re
    import tomllib

    project = tomllib.loads((PKG.parent / "pyproject.toml").read_text())["project"]
    names = {re.split(r"[\[<>=!~ ;]", d, maxsplit=1)[0].lower() for d in project["dependencies"]}
    return {IMPORT_NAMES.get(n, n.replace("-", "_")) for n in names}


def third_party_imports(path: Path) -> dict[str, bool]:
    """Top-level third-party module -> whether every import of it is lazy (inside a function)."""
    import sys

    tree = ast.parse(path.read_text())
    lazy_nodes = {
        id(n)
        for f in ast.walk(tree)
        if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
        for n in ast.walk(f)
    }
    out: dict[str, bool] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods = [a.name.split(".")[0] for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            mods = [node.module.split(".")[0]]
        else:
            continue
        for m in mods:
            if m in sys.stdlib_module_names or m == "saccl":
                continue
            out[m] = out.get(m, True) and id(node) in lazy_nodes
    return out


def test_every_third_party_import_is_a_base_dependency_or_a_guarded_extra():
    base = _base_dependencies()
    bad = []
    for path in MODULES:
        for module, lazy in third_party_imports(path).items():
            via = INDIRECT.get(module, "")
            if module in base or IMPORT_NAMES.get(via, via.replace("-", "_")) in base:
                continue
            extra = EXTRAS.get(module)
            if extra is None:
                bad.append(f"{path.relative_to(PKG)}: {module} is neither a base dependency nor an extra's")
            elif not lazy or f"[{extra}]" not in path.read_text():
                bad.append(
                    f"{path.relative_to(PKG)}: {module} ({extra}) must be imported lazily, with an error naming [{extra}]"
                )
    assert not bad, "\n".join(bad)


def test_the_dependency_check_sees_a_missing_one(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import numpy\nimport leftpad.core\n\ndef g():\n    import ray\n")
    assert third_party_imports(f) == {"numpy": False, "leftpad": False, "ray": True}
    assert "numpy" in _base_dependencies() and "leftpad" not in _base_dependencies()
