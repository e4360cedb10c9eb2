"""``report.md``: the human-readable evaluation report, built from the evaluation document.

The document is the ``metrics.json`` dict of :mod:`simvo.jobs.evaluate`; figures are referenced by
paths relative to the report's folder. Everything a reader needs to interpret the numbers is
stated in the report itself: the window, the truncation, the segment lengths (and whether they
are the KITTI devkit's), the alignment, the classical baseline's scale policy and parameters,
and the corruption semantics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from simvo.io.atomic import atomic_write_text
from simvo.metrics import KITTI_LENGTHS_M
from simvo.report.tables import per_length_table, per_trajectory_table, summary_table


def _lengths_note(lengths_m) -> str:
    lengths = [float(x) for x in lengths_m]
    text = ", ".join(f"{x:g}" for x in lengths)
    if tuple(lengths) == KITTI_LENGTHS_M:
        return f"{text} m (the KITTI devkit's lengths)"
    return f"{text} m (**custom lengths**, not the KITTI devkit's 100..800 m: figures are not comparable to KITTI tables)"


def _pair_step(doc: dict) -> str:
    steps = {e.get("pairs", {}).get("min_step_m") for e in doc["estimators"].values()} - {None}
    return ", ".join(f"{x:g} m" for x in sorted(steps)) or "a threshold"


def _settings_section(doc: dict) -> list[str]:
    s = doc["settings"]
    step = (f"every {s['step_frames']} frames" if s.get("step_frames")
            else "every second of frames (round(rate): 25 at 25 Hz, 10 at 10 Hz)")
    trunc = "none" if s.get("max_length_m") is None else f"{s['max_length_m']:g} m of ground-truth path"
    lines = [
        "## Settings",
        "",
        f"- data: `{s['data']}` ({len(doc['trajectories'])} trajectories)",
        f"- sliding window: {s['window_frames']} frames, {s['overlap_frames']} of overlap "
        f"(windows start every {s['window_frames'] - s['overlap_frames']} frames; each later window contributes only "
        "the motions not yet predicted); poses composed with eq. 2",
        f"- truncation: {trunc}",
        f"- KITTI drift: segment lengths {_lengths_note(s['lengths_m'])}; segment starts {step}; no alignment "
        "(devkit). A trajectory shorter than the shortest length has no drift figure (`-`); its mean leaves it out",
        f"- ATE: RMSE after {s['align']} Umeyama alignment of positions; RPE: consecutive pairs, delta "
        f"{s['rpe_delta_frames']} frame(s), RMSE",
        *_ate_alignment_lines(doc),
        "- Table 1 pools the segments of all trajectories per length (devkit style); Table 2 and the summary "
        "average per-trajectory figures (plain mean over trajectories)",
        "- per-pair errors (summary and Table 2): angle between the estimated and true translation directions of "
        "each consecutive frame pair whose true step exceeds "
        f"{_pair_step(doc)} (pairs whose estimate has no translation are left out and counted), and the angle of "
        "each pair's rotation error; the summary pools every pair of every trajectory (median / mean), Table 2 "
        "gives each trajectory's median. Scale-free: they judge what a front end reads, whatever its scale",
        f"- device: {s.get('device', 'cpu')}",
    ]
    return lines


#: How each ATE was aligned (an evaluation's ``ate_alignment``), as the report says it, with what
#: reproduces it in evo's ``evo_ape``.
ATE_ALIGNMENT_LABELS = {
    "se3": "SE(3) Umeyama on positions (evo_ape --align)",
    "sim3": "Sim(3) Umeyama on positions (evo_ape --align --correct_scale)",
    "none": "none: the positions are collinear, so no rotation is determined; scored unaligned (evo_ape without --align)",
    "centroid": ("centroids matched, rotation identity: the positions are constant (zero motion), so every rotation "
                 "fits equally; evo cannot reproduce it (its Umeyama stops with 'Degenerate covariance rank')"),
}


def _ate_alignment_lines(doc: dict) -> list[str]:
    """One bullet per estimator: how its ATEs were aligned (``ate_alignment``), with the trajectory count."""
    lines = []
    for name, est in doc.get("estimators", {}).items():
        counts: dict[str, int] = {}
        for m in (est.get("trajectories") or {}).values():
            if isinstance(m, dict) and m.get("ate_alignment"):
                counts[m["ate_alignment"]] = counts.get(m["ate_alignment"], 0) + 1
        if counts:
            how = "; ".join(f"{ATE_ALIGNMENT_LABELS.get(k, k)} ({n} trajectories)" for k, n in counts.items())
            lines.append(f"  - ATE of {name}: {how}")
    return lines


def _estimators_section(doc: dict) -> list[str]:
    lines = ["## Estimators", ""]
    for name, est in doc["estimators"].items():
        kind = est["kind"]
        if kind.startswith("model"):
            bits = [f"checkpoint `{est.get('checkpoint')}`"]
            for key, label in (("model_kind", "network"), ("preset", "preset"), ("input_size", "input"),
                               ("epoch", "epoch"), ("num_parameters", "parameters")):
                if est.get(key) is not None:
                    bits.append(f"{label} {est[key]}")
            if est.get("corruption"):
                bits.append(f"inputs corrupted: `{est['corruption']}`")
            lines.append(f"- **{name}**: " + ", ".join(bits))
        else:
            lines.append(f"- **{name}** (baseline): {est.get('description', '')}")
    notes = doc.get("notes") or []
    if notes:
        lines += ["", "Notes:", ""] + [f"- {n}" for n in notes]
    return lines


def _corruption_section(doc: dict) -> list[str]:
    specs = doc["settings"].get("corruptions") or []
    if not specs:
        return []
    return [
        "## Robustness (corrupted inputs)",
        "",
        "Models are also run on inputs perturbed with the training augmentation (`simvo.data.augment`) at the "
        "strengths below; these are the extra rows of the summary (paper Table 3 style). Brightness, contrast and "
        "saturation are drawn once per trajectory (as training draws them once per segment); holes are drawn per "
        "frame and filled with the model's dataset mean colour; every draw is seeded from "
        f"(seed {doc['settings'].get('seed', 0)}, trajectory, frame), so every model sees the same corrupted frames. "
        "The baselines run on clean inputs only.",
        "",
        *[f"- `{c['spec']}`: {c['description']}" for c in specs],
    ]


def _motion_section(doc: dict) -> list[str]:
    """Motion diagnostics: one subsection per model, the zero-motion and mean-motion predictors beside it."""
    from simvo.metrics import motion_diagnostics as md

    diag = doc.get("motion_diagnostics")
    if diag is None:
        return []
    st = diag["settings"]
    lines = [
        "## Motion diagnostics (does the model read motion or replay its prior?)",
        "",
        f"{len(diag['clips'])} clips of {st['clip_frames']} frames ({st['clips_per_trajectory']} per trajectory, "
        f"{st['edge_frames']} frames clear of each end), each run as its own trajectory through the "
        f"{st['window_frames']}/{st['overlap_frames']} sliding window: **moving** (as recorded), **static** (its "
        "first frame repeated: no motion), **reversed** (played backwards: every motion inverted), **stride 2** "
        "(every other frame: motions about twice as long). Translation figures are mean norms per frame pair (m). "
        "static / moving: predicted translation on static clips over that on moving clips. Reversed corr.: "
        "uncentred correlation of predicted with true (inverted) motions, translation and rotation (-1..1; negative: "
        "the model keeps reporting the recorded direction). Stride 2: predicted translation on stride-2 clips over "
        "the true translation on moving clips (a perfect model scores the truth's ratio, given below). `-`: "
        "undefined (nothing predicted). *mean motion* predicts the clips' own mean true motion for every pair: a "
        "model whose figures sit beside it replays a prior. Targets are issue 14's.",
        "",
    ]
    if diag.get("note"):
        return lines + [f"Not measured: {diag['note']}.", ""]
    ests = diag["estimators"]
    refs = {k: ests[k] for k in (md.ZERO_NAME, md.MEAN_NAME) if k in ests}
    models = [k for k in ests if k not in refs]
    truth = next(iter(ests.values()))
    lines += [f"True stride-2 / moving translation ratio on these clips: {truth['stride2_true_ratio']:.3f}; "
              f"true forward motion per pair on the reversed clips: {truth['reversed_true_forward_m']:+.4f} m.", ""]
    for name in models:
        fig = ests[name]
        met = md.targets_met(fig)
        verdicts = ", ".join(f"{key}: {'yes' if ok else 'no'}" for key, ok in met.items())
        lines += [f"### {name}", "", f"Meets {sum(met.values())} of {len(met)} targets ({verdicts}).", "",
                  md.diagnostics_table({name: fig, **refs})]
    if not models:
        lines += [md.diagnostics_table(refs)]
    return lines


def write_report_md(path, doc: dict, figures: Mapping[str, Mapping[str, str]] | None = None,
                    overall_figures: Mapping[str, str] | None = None) -> Path:
    """Write ``report.md``.

    Args:
        path: output path (atomic write).
        doc: the evaluation document (``metrics.json`` content).
        figures: trajectory name -> {"top", "side", "drift", "error"} -> PNG path relative to the report.
        overall_figures: {"drift": path, ...} figures over all trajectories.
    """
    figures = figures or {}
    overall_figures = overall_figures or {}
    lines = ["# simvo evaluation report", ""]
    lines += _settings_section(doc) + [""]
    lines += _estimators_section(doc) + [""]
    lines += ["## Summary (mean over trajectories)", "", summary_table(doc)]
    lines += _corruption_section(doc) + [""]
    clean_only = ("" if not doc["settings"].get("corruptions") else
                  "Clean inputs; the corrupted-input rows are in the summary above.\n")
    lines += ["## Drift per path length (Table 1 style)", "", clean_only, per_length_table(doc)]
    if "drift" in overall_figures:
        lines += [f"![drift per path length]({overall_figures['drift']})", ""]
    lines += ["## Per trajectory (Table 2 style)", "", clean_only, per_trajectory_table(doc)]
    lines += _motion_section(doc)
    lines += ["## Trajectories", "",
              "Top view (x right vs z forward of the first camera) and side view (z forward vs -y up); ground truth "
              "dashed black. Pose files (KITTI and TUM, readable by evo) are under `poses/`.", ""]
    for traj in doc["trajectories"]:
        figs = figures.get(traj["name"], {})
        lines += [f"### {traj['name']}", "",
                  f"{traj['num_frames']} frames ({traj['num_frames_total']} before truncation), "
                  f"{traj['path_length_m']:.1f} m of path, {traj['rate_hz']:g} Hz.", ""]
        for key, label in (("top", "top view"), ("side", "side view"), ("drift", "drift per length"),
                           ("error", "position error")):
            if key in figs:
                lines.append(f"![{label}]({figs[key]})")
        if traj.get("rerun"):
            lines.append(f"\nRerun recording: `{traj['rerun']}` (open with `rerun {traj['rerun']}`)")
        lines.append("")
    return atomic_write_text(Path(path), "\n".join(lines).rstrip() + "\n")
