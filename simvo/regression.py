"""VO regression on the CI scene: render the CI test flights, evaluate the committed checkpoints,
compare with the versioned goldens.

    python -m simvo.regression                 # check (what tests/test_ci_regression.py runs)
    python -m simvo.regression --update        # re-measure and rewrite model/ci/goldens.json on purpose

The test flights come from ``model/ci/recipe.yaml`` (its ``test`` split, re-rendered from the
fixed seeds every time, so a change to the scene or renderer shows up here). The checkpoints
are ``model/ci/{selfattention,deepvo}_small.pt``. The CI flights are short (about 30-60 m), so
the drift metric uses lengths of 5-25 m instead of KITTI's 100-800 m (stated in the goldens).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from simvo.errors import ConfigError
from simvo import resources

CI_DIR = resources.data_dir("model") / "ci"
RECIPE = CI_DIR / "recipe.yaml"
GOLDENS = CI_DIR / "goldens.json"
CHECKPOINTS = {"SelfAttentionVO": CI_DIR / "selfattention_small.pt", "DeepVO": CI_DIR / "deepvo_small.pt"}
LENGTHS_M = (5.0, 10.0, 15.0, 20.0, 25.0)
METRICS = ("t_rel_percent", "r_rel_deg_per_100m", "ate_trans_m")
#: Allowed regression before the test fails: relative to the golden, plus an absolute floor
#: (the same renders and weights reproduce the goldens to float precision on one machine; the
#: tolerance absorbs BLAS and Mesa differences between machines).
TOLERANCE_REL = 0.05
TOLERANCE_ABS = {"t_rel_percent": 0.5, "r_rel_deg_per_100m": 1.0, "ate_trans_m": 0.1}


def render_test_flights(out_root: Path, climates: tuple[str, ...] | None = None) -> Path:
    """Render the recipe's test split under ``out_root``; returns the split's folder."""
    from simvo.generate import generate, plan_recipe

    jobs = [j for j in plan_recipe(RECIPE, out_root) if Path(j.out_root).name == "test"]
    if climates is not None:
        jobs = [j for j in jobs if j.climate in climates]
    if not jobs:
        raise ConfigError(f"{RECIPE}: no test split")
    results = generate(jobs, show_progress=False)
    failed = [r for r in results if r.status == "failed"]
    if failed:
        raise ConfigError(f"rendering the CI test flights failed: {failed[0].message}")
    return Path(out_root) / "test"


def measure(data_dir: Path, out_dir: Path) -> dict:
    """Evaluate the committed checkpoints and baselines on ``data_dir``; returns estimator -> mean metrics."""
    from simvo.evaluate import EvaluateOptions, evaluate

    missing = [str(p) for p in CHECKPOINTS.values() if not p.is_file()]
    if missing:
        raise ConfigError(f"CI checkpoints missing: {', '.join(missing)} (see model/ci/README.md to train them)")
    opts = EvaluateOptions(lengths_m=LENGTHS_M, baselines=("zero",), plots=False, max_length_m=None, seed=0)
    doc = evaluate([str(CHECKPOINTS["SelfAttentionVO"]), str(CHECKPOINTS["DeepVO"])], data_dir, out_dir, opts)
    names = {"selfattention": "SelfAttentionVO", "deepvo": "DeepVO"}
    out = {}
    for name, est in doc["estimators"].items():
        if est["kind"] == "model":
            key = names[est["model_kind"]]
        elif est["kind"] == "baseline-zero":
            key = "zero motion"
        else:
            continue
        out[key] = {m: est["mean"][m] for m in METRICS}
    return out


def groundtruth_checksums(data_dir: Path) -> dict:
    """``climate/trajectory -> [rows, sum |position|]`` of the rendered flights (physics determinism)."""
    import numpy as np

    from simvo.io import midair

    out = {}
    for climate_dir in midair.find_climates(data_dir):
        with midair.open_climate(climate_dir) as c:
            for t in c.trajectories():
                pos = t.read_record().position
                out[f"{climate_dir.name}/{t.name}"] = [len(pos), round(float(np.abs(pos).sum()), 3)]
    return out


def compare(measured: dict, goldens: dict) -> list[str]:
    """Regressions of ``measured`` against ``goldens`` (empty when everything is within tolerance)."""
    problems = []
    for est, gold in goldens["metrics"].items():
        if est not in measured:
            problems.append(f"{est}: not measured")
            continue
        for m in METRICS:
            g, v = gold[m], measured[est][m]
            if v is None or g is None:
                if v != g:
                    problems.append(f"{est} {m}: {v} vs golden {g}")
                continue
            limit = g * (1 + TOLERANCE_REL) + TOLERANCE_ABS[m]
            if v > limit:
                problems.append(f"{est} {m} = {v:.4g} regressed past {limit:.4g} (golden {g:.4g})")
    return problems


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m simvo.regression", description=__doc__.splitlines()[0])
    p.add_argument("--update", action="store_true", help="rewrite model/ci/goldens.json with the measured figures")
    args = p.parse_args(argv)
    from simvo.io.atomic import atomic_write_text

    with tempfile.TemporaryDirectory() as tmp:
        data = render_test_flights(Path(tmp) / "data")
        measured = measure(data, Path(tmp) / "eval")
        checksums = groundtruth_checksums(data)
    print(json.dumps(measured, indent=2))
    if args.update:
        doc = {"recipe": str(RECIPE.relative_to(CI_DIR.parents[1])), "split": "test", "lengths_m": list(LENGTHS_M),
               "tolerance_rel": TOLERANCE_REL, "tolerance_abs": TOLERANCE_ABS, "metrics": measured,
               "groundtruth_checksums": checksums}
        atomic_write_text(GOLDENS, json.dumps(doc, indent=2) + "\n")
        print(f"wrote {GOLDENS}")
        return 0
    problems = compare(measured, json.loads(GOLDENS.read_text()))
    for line in problems:
        print(f"regression: {line}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
