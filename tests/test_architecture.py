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
