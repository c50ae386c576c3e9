"""Imports point one way, down the layers of docs/architecture.md -- every import in every
module of the package, function-local ones included (an AST walk, no import run). The
robot's computer (`onboard`) never imports the world side (physics, tasks' referees,
faults, the episode), and no part imports the command line."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "beaconbot"

BOTTOM = {"errors", "params", "config", "geometry", "tours", "crlb", "raceline", "workers"}
#: layer -> the layers it may import (besides itself)
ALLOWED = {
    "kernels": set(), "errors": set(), "workers": set(), "params": {"errors"}, "crlb": set(),
    "tours": set(),
    "config": {"errors"}, "geometry": {"config", "errors", "tours"},
    "raceline": {"params", "geometry", "tours", "config", "errors"},
    "reference": {"params", "errors"},
    "sensors": BOTTOM,
    "sim": BOTTOM | {"sensors"},
    "onboard": BOTTOM | {"sensors"},
    "tasks": BOTTOM,
    "faults": BOTTOM,
    "episode": BOTTOM | {"sensors", "sim", "onboard", "tasks", "faults"},
    "io": BOTTOM | {"sensors", "sim", "episode"},
    "studies": BOTTOM | {"reference", "sensors", "sim", "onboard", "tasks", "faults",
                         "episode", "io"},
    "commands": None, "cli": None, "__init__": {"episode", "config", "kernels"},   # None: anything
}


def _layer(path: Path) -> str:
    rel = path.relative_to(PKG).with_suffix("")
    return rel.parts[0]


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            if node.module == "beaconbot":
                yield node.lineno, [f"beaconbot.{a.name}" for a in node.names]
            else:
                yield node.lineno, names[:1]
        elif isinstance(node, ast.Import):
            yield node.lineno, [a.name for a in node.names]


def test_imports_point_down_the_layers():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        me = _layer(path)
        allowed = ALLOWED[me]
        for line, mods in _imports(path):
            for mod in mods:
                if not mod.startswith("beaconbot."):
                    continue
                other = mod.split(".")[1]
                if other == me or allowed is None:
                    continue
                if other not in allowed:
                    bad.append(f"{path.relative_to(PKG.parent)}:{line} ({me}) imports {mod}")
    assert not bad, "\n".join(bad)


def test_every_layer_is_known_and_documented():
    layers = {_layer(p) for p in PKG.rglob("*.py")}
    assert layers <= set(ALLOWED), layers - set(ALLOWED)
    for sub in [p for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()]:
        doc = ast.get_docstring(ast.parse((sub / "__init__.py").read_text()))
        assert doc and len(doc) > 100, f"{sub.name}/__init__.py needs a docstring"


def test_the_robot_never_sees_the_world_side():
    """The point of the layers: onboard/ imports no physics, referee, fault or episode."""
    for path in (PKG / "onboard").rglob("*.py"):
        for _, mods in _imports(path):
            for mod in mods:
                assert not mod.startswith(("beaconbot.sim", "beaconbot.tasks",
                                           "beaconbot.faults", "beaconbot.episode",
                                           "mujoco", "dm_control")), (path, mod)
