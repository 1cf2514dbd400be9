"""The layering the README's layout states: each Python layer imports only the layers below it
(every import, a function's own included), and a config's walk from YAML to the C++ core comes
back up a layer only through the callbacks it was handed."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import quadcap
from quadcap import load_config
from quadcap.schema import packaged_config

PACKAGE = Path(quadcap.__file__).parent
# Bottom to top, as README.md's layout lists them; a layer may import its own members.
LAYERS: list[set[str]] = [
    {"schema"},
    {"airframe"},
    {"variants"},
    {"config"},
    {"interrupt"},
    {"formats"},
    {"recovery"},
    {"specs"},
    {
        "fitting",
        "controller",
        "controllability",
        "epsilon",
        "cluster",
        "scenario",
        "flightlog",
        "dataflash",
        "mixer",
        "diagnosis",
        "replay",
        "vehicle",
    },
    {"plotting", "report"},
    {"cli"},
]
FLOOR = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def floor_of(module: str) -> int | None:
    """The layer of a quadcap module (quadcap.formats.hdf5 -> formats), None outside them."""
    parts = module.split(".")
    if parts[0] != "quadcap" or len(parts) < 2:
        return None
    return FLOOR.get(parts[1])


def imported(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, quadcap module) of every import in a module's tree."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "quadcap":
                out += [(node.lineno, f"quadcap.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, node.module))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
    return out


def test_every_module_is_in_a_layer():
    names = {p.stem for p in PACKAGE.glob("*.py")} | {"formats"}
    unplaced = names - set(FLOOR) - {"__init__", "__main__"}
    assert not unplaced, f"modules in no layer of LAYERS (and README's layout): {unplaced}"


def test_no_module_imports_a_layer_above_its_own():
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        own = floor_of(".".join(rel.parts))
        if own is None:
            continue
        for line, module in imported(ast.parse(path.read_text())):
            target = floor_of(module)
            if target is not None and target > own:
                upward.append(f"{rel}.py:{line} imports {module}")
    assert not upward, "imports from a lower layer to a higher one:\n" + "\n".join(upward)


def test_a_simulation_climbs_back_up_only_through_its_callbacks(tmp_path):
    """Traces every quadcap call of a short `simulate` with a progress callback: a call from a
    module into one of a higher layer is a climb back up, and the only ones are the callbacks
    (progress here)."""
    config = load_config(packaged_config("paper"))
    climbs: list[str] = []
    stack: list[int | None] = []

    def progress(steps: int) -> None:  # this test module stands for the CLI: the top layer
        pass

    def trace(frame, event, arg):
        if event == "call":
            name = frame.f_globals.get("__name__") or ""
            own = len(LAYERS) if name == __name__ else floor_of(name)
            caller = next((f for f in reversed(stack) if f is not None), None)
            if own is not None and caller is not None and own > caller:
                climbs.append(f"{name}.{frame.f_code.co_name}")
            stack.append(own)
        elif event == "return" and stack:
            stack.pop()

    from quadcap import scenario

    sys.setprofile(trace)
    try:
        scenario.simulate(config, seed=1, progress=progress, output=tmp_path / "s.h5")
    finally:
        sys.setprofile(None)
    assert climbs, "the progress callback was never called: the trace sees nothing"
    assert set(climbs) == {f"{__name__}.progress"}, sorted(set(climbs))
