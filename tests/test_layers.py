"""The package's layers import only downward (README "Layout"); only ``simvo.sim`` imports mujoco.

Every ``import`` and ``from ... import`` in every module counts, the ones inside functions too
(a lazy import is still a dependency). A module may import its own layer and any layer below.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "simvo"

#: Layer of each top-level unit of the package (a module or a subpackage), bottom first.
LAYERS: list[set[str]] = [
    {"geometry", "trajectory", "errors", "config", "resources", "rates"},  # foundation
    {"io", "sim", "sensors", "models", "metrics", "flight"},  # formats, physics and rendering, sensors, networks, flight software
    {"data", "inference", "training", "baselines", "report"},  # datasets, running and training models
    {"stream", "envs"},  # live inference, closed loop
    {"jobs"},  # generate, evaluate, fly, view, regression, study
    {"bench"},  # benchmarks of the jobs
    {"commands", "cli", "__main__"},  # the command line
]
LAYER_OF = {unit: i for i, units in enumerate(LAYERS) for unit in units}

#: The only upward import: ``import simvo`` registers the Gymnasium envs (a string entry point;
#: ``simvo.envs`` itself imports gymnasium's registry only, none of simvo).
ALLOWED = {("__init__", "envs")}


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "simvo":
                for a in node.names:
                    yield node.lineno, f"simvo.{a.name}"
            else:
                yield node.lineno, node.module


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        yield path, ".".join(rel.parts)


def test_every_unit_has_a_layer():
    units = {_unit(m) for _, m in _modules()} - {"__init__"}
    assert units <= set(LAYER_OF), f"units without a layer: {sorted(units - set(LAYER_OF))}"


def test_imports_go_downward_only():
    upward = []
    for path, module in _modules():
        src = _unit(module)
        for line, target in _imports(path):
            if target == "__version__" or not target.startswith("simvo."):
                continue
            dst = _unit(target)
            if dst in ("__init__", "__version__") or src == "__init__" and (src, dst) in ALLOWED:
                continue
            if src == "__init__":
                upward.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {target}")
                continue
            if LAYER_OF.get(dst, -1) > LAYER_OF[src]:
                upward.append(f"{path.relative_to(PACKAGE.parent)}:{line} ({src}, layer {LAYER_OF[src]}) imports "
                              f"{target} (layer {LAYER_OF[dst]})")
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_only_the_sim_layer_imports_mujoco():
    found = [f"{p.relative_to(PACKAGE.parent)}:{line}" for p, m in _modules() for line, t in _imports(p)
             if t.split(".")[0] == "mujoco" and _unit(m) != "sim"]
    assert not found, f"mujoco imported outside simvo/sim: {found}"


@pytest.mark.parametrize("units", LAYERS)
def test_each_layer_is_documented_in_the_readme(units):
    readme = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    assert all(f"`{u}`" in readme or f"`{u}/`" in readme or f"`{u}.py`" in readme for u in units - {"__main__"})
