"""VO regression on the CI scene: render the CI test flights, evaluate the committed checkpoints,
compare with the versioned goldens.

    simvo regression                 # check (what tests/test_ci_regression.py runs)
    simvo regression --update        # re-measure and rewrite model/ci/goldens.json on purpose

The test flights come from ``model/ci/recipe.yaml`` (its ``test`` split, re-rendered from the
fixed seeds every time, colour only, so a change to the scene or renderer shows up here): the
data the committed checkpoints were trained for (the retrained ``recipe_v2`` models did not beat
them, ``model/ci/README.md``). The checkpoints are ``model/ci/{selfattention,deepvo}_small.pt``.
The CI flights are short (about 30-60 m), so the drift metric uses lengths of 5-25 m instead of
KITTI's 100-800 m (stated in the goldens).

The motion diagnostics (issue 14: static, reversed and stride-2 clips cut from the test flights,
:mod:`simvo.metrics.motion_diagnostics`) of both checkpoints and of the zero-motion and
mean-motion predictors are measured and printed too (:func:`motion_figures`), ``--update``
stores them in the goldens under ``motion_diagnostics``, and the models' gated figures
(:data:`MOTION_GATED`) must stay within their tolerance of the goldens, either way, like the drift
figures (:func:`compare_motion`). :func:`motion_target_misses` says which of issue 14's targets
(:data:`MOTION_TARGETS`) a model misses.
"""

from __future__ import annotations

import json
import math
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
#: Motion-diagnostic clips: 60 frames, 3 per test flight (12 clips of each kind on the 4 test flights).
MOTION_CLIP_FRAMES = 60
MOTION_CLIPS_PER_TRAJECTORY = 3
#: The diagnostics figures reported (see simvo.metrics.motion_diagnostics).
MOTION_FIGURES = ("moving_pred_trans_m", "moving_true_trans_m", "static_pred_trans_m", "static_fraction",
                  "reversed_corr_translation", "reversed_corr_rotation", "reversed_pred_forward_m",
                  "reversed_true_forward_m", "stride2_pred_trans_m", "stride2_ratio", "stride2_true_ratio")
_NAMES = {"selfattention": "SelfAttentionVO", "deepvo": "DeepVO"}
#: Allowed change either way before the test fails: relative to the golden, plus an absolute floor
#: (the same renders and weights reproduce the goldens to float precision on one machine; the
#: tolerance absorbs BLAS and Mesa differences between machines).
TOLERANCE_REL = 0.05
TOLERANCE_ABS = {"t_rel_percent": 0.5, "r_rel_deg_per_100m": 1.0, "ate_trans_m": 0.1}
#: Motion-diagnostic figures gated against the goldens (each model), with their tolerance either way:
#: relative to the golden plus an absolute floor (fractions, correlations and ratios are O(1)).
MOTION_GATED = ("static_fraction", "reversed_corr_translation", "stride2_ratio")
MOTION_TOLERANCE_REL = 0.05
MOTION_TOLERANCE_ABS = 0.05
#: Issue 14's targets for a model that reads motion: (lowest, highest) allowed, None = unbounded.
MOTION_TARGETS = {"static_fraction": (None, 0.10), "reversed_corr_translation": (0.8, None),
                  "stride2_ratio": (1.6, 2.4)}
#: Rows computed from the ground truth alone, compared to float round-off (relative, floor 1).
EXACT_ROWS = ("zero motion",)
EXACT_REL = 1e-6


def render_test_flights(out_root: Path, climates: tuple[str, ...] | None = None) -> Path:
    """Render the recipe's test split under ``out_root``; returns the split's folder."""
    from simvo.jobs.generate import generate

    results = generate(_test_jobs(out_root, climates), show_progress=False)
    failed = [r for r in results if r.status == "failed"]
    if failed:
        raise ConfigError(f"rendering the CI test flights failed: {failed[0].message}")
    return Path(out_root) / "test"


def evaluate_checkpoints(data_dir: Path, out_dir: Path) -> dict:
    """Evaluate the committed checkpoints and the zero-motion baseline on ``data_dir``, motion diagnostics
    included; returns the evaluation document (:mod:`simvo.jobs.evaluate`)."""
    from simvo.jobs.evaluate import EvaluateOptions, evaluate

    missing = [str(p) for p in CHECKPOINTS.values() if not p.is_file()]
    if missing:
        raise ConfigError(f"CI checkpoints missing: {', '.join(missing)} (see model/ci/README.md to train them)")
    opts = EvaluateOptions(lengths_m=LENGTHS_M, baselines=("zero",), plots=False, max_length_m=None, seed=0,
                           motion_clip_frames=MOTION_CLIP_FRAMES,
                           motion_clips_per_trajectory=MOTION_CLIPS_PER_TRAJECTORY)
    return evaluate([str(CHECKPOINTS["SelfAttentionVO"]), str(CHECKPOINTS["DeepVO"])], data_dir, out_dir, opts)


def motion_figures(doc: dict) -> dict:
    """``estimator -> {figure: value}`` (:data:`MOTION_FIGURES`) of the motion diagnostics of an evaluation
    document: SelfAttentionVO, DeepVO, zero motion, mean motion."""
    diag = doc.get("motion_diagnostics") or {}
    if not diag.get("estimators"):
        raise ConfigError(f"no motion diagnostics measured: {diag.get('note', 'the evaluation ran without them')}")
    out = {}
    for name, fig in diag["estimators"].items():
        est = doc["estimators"].get(name)
        key = _NAMES.get(est["model_kind"], name) if est is not None and est["kind"] == "model" else name
        out[key] = {k: fig[k] for k in MOTION_FIGURES}
    return out


def measure(data_dir: Path, out_dir: Path, doc: dict | None = None) -> dict:
    """Estimator -> mean metrics of the committed checkpoints and zero motion on ``data_dir`` (evaluated
    here unless ``doc``, an evaluation document of :func:`evaluate_checkpoints`, is given)."""
    if doc is None:
        doc = evaluate_checkpoints(data_dir, out_dir)
    out = {}
    for name, est in doc["estimators"].items():
        if est["kind"] == "model":
            key = _NAMES[est["model_kind"]]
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
    """Figures of ``measured`` outside the goldens' tolerance (empty when everything agrees).

    Two-sided: a figure that improved past the tolerance is reported too (update the goldens on
    purpose, ``--update``, so the next regression is measured from there). Rows that depend on the
    ground truth alone (:data:`EXACT_ROWS`: zero motion) must match to float round-off
    (:data:`EXACT_REL`): any difference there means the flights or the metrics changed.
    """
    problems = []
    for est, gold in goldens["metrics"].items():
        if est not in measured:
            problems.append(f"{est}: not measured")
            continue
        for m in METRICS:
            g, v = gold[m], measured[est][m]
            if v is None or g is None or not (math.isfinite(v) and math.isfinite(g)):
                same = v is None and g is None or (v is not None and g is not None and
                                                   (v == g or (math.isnan(v) and math.isnan(g))))
                if not same:
                    problems.append(f"{est} {m}: {v} vs golden {g}")
                continue
            if est in EXACT_ROWS:
                if abs(v - g) > EXACT_REL * max(abs(g), 1.0):
                    problems.append(f"{est} {m} = {v:.10g} differs from its golden {g:.10g} (ground truth only: "
                                    "the flights or the metric changed)")
                continue
            tol = abs(g) * TOLERANCE_REL + TOLERANCE_ABS[m]
            if v > g + tol:
                problems.append(f"{est} {m} = {v:.4g} regressed past {g + tol:.4g} (golden {g:.4g})")
            elif v < g - tol:
                problems.append(f"{est} {m} = {v:.4g} improved past {g - tol:.4g} (golden {g:.4g}): update the "
                                "goldens on purpose (simvo regression --update)")
    return problems


def compare_motion(motion: dict, goldens: dict) -> list[str]:
    """Gated motion-diagnostic figures (:data:`MOTION_GATED`) of the models (SelfAttentionVO, DeepVO)
    outside their tolerance of the goldens, either way (empty when everything agrees)."""
    gold = (goldens.get("motion_diagnostics") or {}).get("figures") or {}
    problems = []
    for est in CHECKPOINTS:
        if est not in gold:
            problems.append(f"{est}: no motion-diagnostic goldens (simvo regression --update)")
            continue
        if est not in motion:
            problems.append(f"{est}: motion diagnostics not measured")
            continue
        for k in MOTION_GATED:
            g, v = gold[est].get(k), motion[est].get(k)
            if g is None or v is None or not (math.isfinite(g) and math.isfinite(v)):
                if not (g is None and v is None):
                    problems.append(f"{est} {k}: {v} vs golden {g}")
                continue
            tol = abs(g) * MOTION_TOLERANCE_REL + MOTION_TOLERANCE_ABS
            if abs(v - g) > tol:
                problems.append(f"{est} {k} = {v:.4g} moved past its golden {g:.4g} +- {tol:.3g}; update the goldens "
                                "on purpose if this is meant (simvo regression --update)")
    return problems


def motion_target_misses(figures: dict) -> list[str]:
    """Issue 14's targets (:data:`MOTION_TARGETS`) that one estimator's figures miss, as lines."""
    misses = []
    for k, (lo, hi) in MOTION_TARGETS.items():
        v = figures.get(k)
        if v is None or not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
            want = f">= {lo}" if hi is None else (f"<= {hi}" if lo is None else f"in {lo}-{hi}")
            misses.append(f"{k} = {v if v is None else f'{v:.3g}'} (target {want})")
    return misses


def motion_report(motion: dict) -> str:
    """The motion diagnostics as printed by ``simvo regression`` (a markdown table), with the
    targets each model misses."""
    from simvo.metrics.motion_diagnostics import diagnostics_table

    lines = [f"motion diagnostics ({MOTION_CLIPS_PER_TRAJECTORY} clips of {MOTION_CLIP_FRAMES} frames per test "
             f"flight; gated against the goldens: {', '.join(MOTION_GATED)}):", diagnostics_table(motion).rstrip()]
    for est in CHECKPOINTS:
        if est in motion:
            misses = motion_target_misses(motion[est])
            lines.append(f"{est}: {'meets every issue-14 target' if not misses else 'misses ' + '; '.join(misses)}")
    return "\n".join(lines) + "\n"


#: Output-policy kind of a kept --out folder (rendered data and evaluation).
OUTPUT_KIND = "regression-run"


def _test_jobs(out_root: Path, climates: tuple[str, ...] | None = None) -> list:
    """The generate jobs of the recipe's test split (colour only), planned under ``out_root``."""
    import dataclasses

    from simvo.jobs.generate import plan_recipe

    # colour only: the models read nothing else (the recipe's depth view is for measuring the flow)
    jobs = [dataclasses.replace(j, views=("color_left",)) for j in plan_recipe(RECIPE, out_root)
            if Path(j.out_root).name == "test"]
    if climates is not None:
        jobs = [j for j in jobs if j.climate in climates]
    if not jobs:
        raise ConfigError(f"{RECIPE}: no test split")
    return jobs


def read_goldens(path: Path = None) -> dict:
    """The goldens document, checked for the keys :func:`compare` and :func:`compare_motion` read.

    Raises:
        ConfigError: missing, not JSON or not a goldens document (one line, before any rendering).
    """
    path = GOLDENS if path is None else Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"goldens {path} not found (simvo regression --update writes it)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"goldens {path}: not a JSON file ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("metrics"), dict) or not all(
            isinstance(doc["metrics"].get(est), dict) for est in CHECKPOINTS):
        raise ConfigError(f"goldens {path}: not a simvo goldens file (it needs 'metrics' for "
                          f"{', '.join(CHECKPOINTS)}); restore it from git or rerun with --update")
    return doc


def preflight(update: bool) -> dict | None:
    """Every check that needs no rendering, before the rendering: the recipe and its test split, the
    checkpoints, and (without ``update``) the goldens. Returns the goldens (None with ``update``)."""
    with tempfile.TemporaryDirectory(prefix="simvo-regression-plan-") as tmp:
        _test_jobs(Path(tmp))  # only plans: nothing is rendered
    missing = [str(p) for p in CHECKPOINTS.values() if not p.is_file()]
    if missing:
        raise ConfigError(f"CI checkpoints missing: {', '.join(missing)} (see model/ci/README.md to train them)")
    return None if update else read_goldens()


def run_regression(update: bool = False, out: Path | None = None, overwrite: bool = False) -> int:
    """The regression check (or, with ``update``, the goldens rewrite); returns the exit code.

    The rendered data and the evaluation go to ``out`` (kept; the output policy applies) or to a
    marked temporary folder in the system temp folder, removed at the end, on an error and on
    SIGTERM / SIGINT (``simvo.cli`` turns those into an exception, so clean-up runs).
    """
    import shutil

    from simvo.io.atomic import atomic_write_text, make_temp_dir
    from simvo.io.output_policy import check_output, claim_folder, os_errors

    goldens = preflight(update)
    if out is not None:
        check = check_output(out, kind=OUTPUT_KIND, folder=True, inputs=[RECIPE, GOLDENS, *CHECKPOINTS.values()],
                             overwrite=overwrite)
        if check.replaces:
            with os_errors(f"--out {out}"):
                shutil.rmtree(check.path)  # an earlier regression run of simvo's (or --overwrite)
        with os_errors(f"--out {out}"):
            claim_folder(out, OUTPUT_KIND, trees=("data", "eval"))
        work, scratch = Path(out), None
    else:
        work = scratch = make_temp_dir(tempfile.gettempdir(), "simvo-regression")
    try:
        data = render_test_flights(work / "data")
        evaluation = evaluate_checkpoints(data, work / "eval")
        measured = measure(data, work / "eval", evaluation)
        motion = motion_figures(evaluation)
        checksums = groundtruth_checksums(data)
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    print(json.dumps(measured, indent=2))
    print(motion_report(motion))
    if update:
        doc = {"recipe": str(RECIPE.relative_to(CI_DIR.parents[1])), "split": "test", "lengths_m": list(LENGTHS_M),
               "tolerance_rel": TOLERANCE_REL, "tolerance_abs": TOLERANCE_ABS, "metrics": measured,
               "motion_diagnostics": {"clip_frames": MOTION_CLIP_FRAMES,
                                      "clips_per_trajectory": MOTION_CLIPS_PER_TRAJECTORY, "figures": motion},
               "groundtruth_checksums": checksums}
        with os_errors(f"goldens {GOLDENS}"):
            atomic_write_text(GOLDENS, json.dumps(doc, indent=2) + "\n")
        print(f"wrote {GOLDENS}")
        return 0
    problems = compare(measured, goldens) + compare_motion(motion, goldens)
    for line in problems:
        print(f"regression: {line}", file=sys.stderr)
    return 1 if problems else 0


def add_arguments(p) -> None:
    """The options of ``simvo regression`` / ``python -m simvo.jobs.regression``."""
    from simvo.io.output_policy import output_option

    p.add_argument("--update", action="store_true", help="rewrite model/ci/goldens.json with the measured figures")
    output_option(p, "--out", kind=OUTPUT_KIND, folder=True, default=None, metavar="DIR",
                  help="keep the rendered test flights and the evaluation in DIR (a new, empty or earlier "
                       "regression folder); unset: a temporary folder, removed at the end and on SIGTERM/SIGINT")
    p.add_argument("--overwrite", action="store_true", help="replace an --out folder that simvo did not write")


def run(args) -> int:
    return run_regression(update=args.update, out=None if args.out is None else Path(args.out),
                          overwrite=args.overwrite)


def main(argv=None) -> int:
    """``python -m simvo.jobs.regression [ARGS]``, the same as ``simvo regression [ARGS]``: every error one
    line (``--debug`` or SIMVO_DEBUG=1: the traceback), temporary work removed on SIGTERM / SIGINT."""
    import argparse

    from simvo.errors import debug_requested, run_reporting

    p = argparse.ArgumentParser(prog="python -m simvo.jobs.regression", description=__doc__.splitlines()[0])
    add_arguments(p)
    p.add_argument("--debug", action="store_true", help="show the traceback of an error (or SIMVO_DEBUG=1)")
    args = p.parse_args(argv)
    return run_reporting(lambda: run(args), debug=debug_requested(args.debug), prog="regression")


if __name__ == "__main__":
    sys.exit(main())
