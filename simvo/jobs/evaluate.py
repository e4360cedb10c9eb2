"""Evaluation of trained VO models on whole trajectories (the library behind ``simvo evaluate``).

For every trajectory of a data folder (Mid-Air layout: every climate found by
:func:`simvo.io.midair.find_climates`, every trajectory; or KITTI odometry sequences), truncated
at ``max_length_m`` of ground-truth path (the paper: 1,000 m):

1. every checkpoint's model runs over the whole trajectory with the overlapping sliding window
   (:mod:`simvo.inference.sliding_window`), on clean inputs and on each corruption
   (:mod:`simvo.inference.corruption`);
2. the baselines run (:mod:`simvo.baselines`: zero motion, classical OpenCV VO);
3. each estimate is scored against the ground truth (:func:`trajectory_metrics`: KITTI drift,
   ATE, RPE) and written as KITTI and TUM pose files.

Then ``metrics.json`` (the *evaluation document*, below), ``report.md`` and the figures are
written, and optionally one rerun recording per trajectory. The whole output folder is built
beside ``out`` and renamed onto it at the end (:func:`simvo.io.atomic.atomic_dir`), so a failed
run leaves the previous output as it was.

Output folder::

    metrics.json  report.md
    poses/<trajectory>/groundtruth.{kitti,tum}.txt  poses/<trajectory>/<estimator>.{kitti,tum}.txt
    plots/<trajectory>_{top,side,drift,error}.png   plots/drift_per_length.png
    rerun/<trajectory>.rrd                           (with rerun=True)

4. with ``motion_clip_frames`` set, every model also runs on motion-diagnostic clips cut from the
   (truncated) trajectories: static, reversed and stride-2 clips
   (:mod:`simvo.inference.diagnostics`, figures defined in :mod:`simvo.metrics.motion_diagnostics`),
   scored beside the zero-motion and mean-motion predictors (``motion_diagnostics`` below).

Evaluation document (``metrics.json``)::

    format "simvo-evaluation", version 1, settings {...}, notes [...],
    trajectories: [{name, slug, num_frames, num_frames_total, rate_hz, path_length_m, step_frames}],
    estimators: {name: {slug, kind, checkpoint, model_kind, preset, corruption, base_name, ...,
                        trajectories: {trajectory name: metrics (see trajectory_metrics)},
                        mean: {t_rel_percent, r_rel_deg_per_100m, ate_trans_m, ate_rot_deg, rpe_trans_m,
                               rpe_rot_deg, num_trajectories, num_trajectories_with_drift},
                        per_length: {"100": {num_segments, t_rel_percent, r_rel_deg_per_100m} | null, ...},
                        pooled: {num_segments, t_rel_percent, r_rel_deg_per_100m},
                        pairs: {num_pairs, min_step_m, num_direction_pairs, num_pairs_without_direction,
                                dir_err_median_deg, dir_err_mean_deg, rot_err_median_deg, rot_err_mean_deg}}}

    motion_diagnostics: {settings, clips [{trajectory, start_frame}], estimators {name: figures}, note?}
                        (absent when motion_clip_frames is None)

``mean`` is the plain mean over trajectories (those without a drift figure are left out of the
drift means); ``per_length`` and ``pooled`` average every segment of every trajectory; ``pairs``
(:mod:`simvo.metrics.pair_errors`: translation-direction error of every pair whose ground-truth step
exceeds ``min_step_m``, rotation error of every pair, deg) pools every consecutive frame pair of
every trajectory, for models and baselines alike, so a front end is judged on what it reads.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from simvo import __version__
from simvo import geometry as geo
from simvo.baselines.classical_vo import SCALE_POLICIES, ClassicalVOConfig, ScalePolicy
from simvo.baselines.runner import BASELINES, baseline_entries, run_baselines
from simvo.errors import ConfigError, SimvoError, TrajectoryError
from simvo.metrics import KITTI_LENGTHS_M, AlignmentError, ate, default_step_frames, kitti_drift, rpe
from simvo.metrics.pair_errors import MIN_STEP_M, PairErrors, pair_errors, pool_pair_errors
from simvo.trajectory import Trajectory
from simvo.models.devices import resolve_device  # noqa: F401  (re-exported)
from simvo.training.checkpoints import LoadedModel, load_models  # noqa: F401  (re-exported: simvo.jobs.evaluate.load_models)

DOC_FORMAT = "simvo-evaluation"
#: The output-policy kind of an evaluation folder (:mod:`simvo.io.output_policy`).
OUTPUT_KIND = "evaluation"


@dataclass
class EvaluateOptions:
    """Settings of one evaluation (see ``simvo evaluate --help`` for each).

    Attributes:
        window_frames, overlap_frames: sliding window (paper: 30 / 15).
        max_length_m: truncate trajectories at this ground-truth path length; None = off.
        lengths_m: KITTI drift segment lengths, metres (default the devkit's 100..800).
        step_frames: drift segment-start spacing; None = one second of frames.
        align: ATE/RPE alignment, "se3" or "sim3".
        rpe_delta_frames: RPE frame step.
        baselines: subset of :data:`BASELINES`.
        classical_scale: the classical baseline's scale policy ("oracle" or "sim3").
        classical_config: its OpenCV parameters.
        intrinsics_px: (fx, fy, cx, cy) at native resolution; overrides Mid-Air's 90 degree FOV
            and KITTI's calib.txt.
        corruptions: corruption specs (:func:`simvo.inference.corruption.parse_corruption`).
        rerun: write a rerun recording per trajectory.
        plots: write figures.
        batch_windows: windows per forward pass.
        device: "auto" (CUDA if available), "cpu", "cuda", ...
        seed: seeds the corruptions.
        motion_clip_frames: frames per motion-diagnostic clip (None: no diagnostics).
        motion_clips_per_trajectory: diagnostic clips cut from each trajectory.
    """

    window_frames: int = 30
    overlap_frames: int = 15
    max_length_m: float | None = 1000.0
    lengths_m: tuple[float, ...] = KITTI_LENGTHS_M
    step_frames: int | None = None
    align: str = "se3"
    rpe_delta_frames: int = 1
    baselines: tuple[str, ...] = BASELINES
    classical_scale: ScalePolicy = "oracle"
    classical_config: ClassicalVOConfig = field(default_factory=ClassicalVOConfig)
    intrinsics_px: tuple[float, float, float, float] | None = None
    corruptions: tuple[str, ...] = ()
    rerun: bool = False
    plots: bool = True
    batch_windows: int = 8
    device: str = "auto"
    seed: int = 0
    motion_clip_frames: int | None = 60
    motion_clips_per_trajectory: int = 3

    def check(self) -> None:
        from simvo.inference import check_window

        check_window(self.window_frames, self.overlap_frames)
        if self.align not in ("se3", "sim3"):
            raise ConfigError(f"align must be se3 or sim3, got {self.align!r}")
        bad = [b for b in self.baselines if b not in BASELINES]
        if bad:
            raise ConfigError(f"unknown baseline(s) {bad}; choose from {', '.join(BASELINES)} or none")
        if self.classical_scale not in SCALE_POLICIES:
            raise ConfigError(f"classical scale must be one of {', '.join(SCALE_POLICIES)}, got {self.classical_scale!r}")
        if not self.lengths_m or any(not (x > 0 and math.isfinite(x)) for x in self.lengths_m):
            raise ConfigError(f"segment lengths must be positive metres, got {self.lengths_m}")
        if self.max_length_m is not None and not self.max_length_m > 0:
            raise ConfigError(f"max length must be positive metres or None, got {self.max_length_m}")
        if self.motion_clip_frames is not None and self.motion_clip_frames < 2:
            raise ConfigError(f"motion clips need at least 2 frames, got {self.motion_clip_frames}")
        if self.motion_clips_per_trajectory < 1:
            raise ConfigError(f"motion clips per trajectory must be at least 1, got {self.motion_clips_per_trajectory}")


def slugify(name: str) -> str:
    """A file-name-safe version of a name ("Kite/sunny/trajectory_0000" -> "Kite_sunny_trajectory_0000")."""
    s = re.sub(r"[^A-Za-z0-9._=-]+", "_", name).strip("._")
    return s or "unnamed"


def _finite(x) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


# ----------------------------------------------------------------------------- metrics


def trajectory_metrics(T_gt, T_est, *, rate_hz: float, lengths_m=KITTI_LENGTHS_M, step_frames: int | None = None,
                       align: str = "se3", rpe_delta_frames: int = 1, min_step_m: float = MIN_STEP_M) -> dict:
    """Every figure of one estimate against its ground truth, JSON-ready (NaN -> None).

    Args:
        T_gt, T_est: (N, 4, 4) poses (or Trajectories), frame by frame, already truncated.
        rate_hz: frame rate (default drift step = one second of frames).
        lengths_m, step_frames: KITTI drift settings.
        align: ATE/RPE alignment, the same for every estimate (zero motion's constant positions
            align rigidly by their centroid, :func:`simvo.metrics.alignment.umeyama_alignment`); an
            estimate that cannot be aligned (collinear positions) is scored unaligned, and
            ``ate_align`` says so.
        rpe_delta_frames: RPE frame step.
        min_step_m: per-pair errors: ground-truth steps at or below this get no direction figure.

    Returns:
        {t_rel_percent, r_rel_deg_per_100m, num_segments, step_frames, per_length {"100": {...} | None},
        ate_trans_m, ate_rot_deg, ate_align, ate_alignment (how the ATE was aligned, in words:
        :func:`ate_alignment_label`), ate_scale, rpe {delta_frames, num_pairs, trans_rmse_m, rot_rmse_deg},
        pairs (:meth:`simvo.metrics.pair_errors.PairErrors.summary`: per-pair translation-direction and
        rotation errors, median and mean, deg)}
    """
    step = step_frames or default_step_frames(rate_hz)
    drift = kitti_drift(T_gt, T_est, lengths_m=lengths_m, step_frames=step, rate_hz=rate_hz)
    align_used = align
    try:
        abs_err = ate(T_gt, T_est, align=align)
    except AlignmentError:
        align_used = "none"
        abs_err = ate(T_gt, T_est, align="none")
    try:
        rel = rpe(T_gt, T_est, delta_frames=rpe_delta_frames, align=align_used)
        rpe_doc = {"delta_frames": rpe_delta_frames, "num_pairs": int(rel.pairs.shape[0]),
                   "trans_rmse_m": _finite(rel.trans_rmse_m), "rot_rmse_deg": _finite(rel.rot_rmse_deg)}
    except (TrajectoryError, AlignmentError):
        rpe_doc = {"delta_frames": rpe_delta_frames, "num_pairs": 0, "trans_rmse_m": None, "rot_rmse_deg": None}
    return {
        "t_rel_percent": _finite(drift.t_rel_percent),
        "r_rel_deg_per_100m": _finite(drift.r_rel_deg_per_100m),
        "num_segments": len(drift.segments),
        "step_frames": step,
        "per_length": {
            f"{length:g}": None if ld is None else {
                "num_segments": ld.num_segments, "t_rel_percent": ld.t_err_percent,
                "r_rel_deg_per_100m": ld.r_err_deg_per_100m}
            for length, ld in drift.per_length.items()
        },
        "ate_trans_m": _finite(abs_err.trans_rmse_m),
        "ate_rot_deg": _finite(abs_err.rot_rmse_deg),
        "ate_align": align_used,
        "ate_alignment": ate_alignment_label(align_used, T_gt, T_est),
        "ate_scale": float(abs_err.transform.scale),
        "rpe": rpe_doc,
        "pairs": pair_errors(T_gt, T_est, min_step_m=min_step_m).summary(),
    }


def ate_alignment_label(align_used: str, T_gt, T_est) -> str:
    """The key of :data:`simvo.report.report_md.ATE_ALIGNMENT_LABELS` saying how :func:`simvo.metrics.ate` aligned ``T_est``:
    ``centroid`` where rigid alignment met constant positions (the zero-motion baseline), else ``align_used``."""
    from simvo.metrics.alignment import DEGENERACY_RTOL

    def positions(T):
        T = T.as_matrices() if hasattr(T, "as_matrices") else np.asarray(T, float)
        return T[:, :3, 3]

    if align_used == "se3":
        pe, pg = positions(T_est), positions(T_gt)
        var_e = float(np.sum((pe - pe.mean(0)) ** 2)) / len(pe)
        var_g = float(np.sum((pg - pg.mean(0)) ** 2)) / len(pg)
        if var_e <= DEGENERACY_RTOL * max(var_g, 1e-300):
            return "centroid"
    return align_used


def summarize_estimator(per_traj: dict[str, dict], lengths_m) -> tuple[dict, dict, dict]:
    """(mean over trajectories, per-length pooled over segments, all segments pooled) of one estimator."""
    def mean_of(values):
        vals = [v for v in values if v is not None]
        return float(np.mean(vals)) if vals else None

    ms = list(per_traj.values())
    mean = {
        "t_rel_percent": mean_of(m["t_rel_percent"] for m in ms),
        "r_rel_deg_per_100m": mean_of(m["r_rel_deg_per_100m"] for m in ms),
        "ate_trans_m": mean_of(m["ate_trans_m"] for m in ms),
        "ate_rot_deg": mean_of(m["ate_rot_deg"] for m in ms),
        "rpe_trans_m": mean_of(m["rpe"]["trans_rmse_m"] for m in ms),
        "rpe_rot_deg": mean_of(m["rpe"]["rot_rmse_deg"] for m in ms),
        "num_trajectories": len(ms),
        "num_trajectories_with_drift": sum(m["t_rel_percent"] is not None for m in ms),
    }
    per_length, tot_n, tot_t, tot_r = {}, 0, 0.0, 0.0
    for length in lengths_m:
        key = f"{float(length):g}"
        entries = [m["per_length"].get(key) for m in ms]
        entries = [e for e in entries if e]
        n = sum(e["num_segments"] for e in entries)
        if n:
            t = sum(e["num_segments"] * e["t_rel_percent"] for e in entries)
            r = sum(e["num_segments"] * e["r_rel_deg_per_100m"] for e in entries)
            per_length[key] = {"num_segments": n, "t_rel_percent": t / n, "r_rel_deg_per_100m": r / n}
            tot_n, tot_t, tot_r = tot_n + n, tot_t + t, tot_r + r
        else:
            per_length[key] = None
    pooled = {"num_segments": tot_n, "t_rel_percent": tot_t / tot_n if tot_n else None,
              "r_rel_deg_per_100m": tot_r / tot_n if tot_n else None}
    return mean, per_length, pooled


# ----------------------------------------------------------------------------- data


@dataclass
class EvalSequence:
    """One trajectory to evaluate (ground truth in the KITTI convention).

    Attributes:
        name: id relative to the data root (``Kite_test/cloudy/trajectory_3000``, ``kitti/07``).
        image_paths: the F colour images.
        gt: camera-rate ground truth, KITTI convention, with timestamps (seconds).
        rate_hz: camera rate.
        K: (3, 3) intrinsics at native resolution, or None when unknown.
        K_source: where K came from (for the report).
    """

    name: str
    image_paths: list[Path]
    gt: Trajectory
    rate_hz: float
    K: np.ndarray | None
    K_source: str


def load_sequences(data, intrinsics_px=None) -> list[EvalSequence]:
    """Every trajectory with ground truth under ``data`` (Mid-Air layout or KITTI), sorted by name.

    Mid-Air: K from the 90 degree field of view (f = W/2, centre W/2, H/2), timestamps j/25 s.
    KITTI: K from ``calib.txt`` (P2) when present, timestamps from ``times.txt`` when present.
    ``intrinsics_px`` (fx, fy, cx, cy) overrides both.
    """
    from simvo.data.sources import discover_sequences
    from simvo.geometry import intrinsics_from_fov
    from simvo.io import midair
    from simvo.io.images import read_color
    from simvo.io.poses import read_kitti_calib_K, read_kitti_sequence

    data = Path(data)
    is_midair = bool(midair.find_climates(data))
    out = []
    for seq in discover_sequences(data):
        paths = [Path(p) for p in seq.image_paths]
        n = len(paths)
        ts = np.arange(n) / seq.rate_hz
        if not is_midair:  # KITTI: times.txt where present and strictly increasing
            kitti_ts = read_kitti_sequence(paths[0].parent.parent).timestamps_s
            if kitti_ts.shape == (n,) and np.all(np.diff(kitti_ts) > 0):
                ts = kitti_ts
        gt = Trajectory.from_matrices(seq.T_w_cam, ts)
        check_groundtruth_positions(seq.name, gt.positions_xyz)
        # simvo's K has pixel corners at integers (geometry.intrinsics_from_fov); a calibration (KITTI's
        # calib.txt, a user's --intrinsics) is taken to have OpenCV's pixel centres at integers
        if intrinsics_px is not None:
            fx, fy, cx, cy = intrinsics_px
            K = geo.intrinsics_to_pixel_corners(np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]))
            src = "given (--intrinsics, OpenCV pixel centres)"
        elif is_midair:
            h, w = read_color(paths[0]).shape[:2]
            K, src = intrinsics_from_fov(w, h, 90.0), "Mid-Air 90 degree field of view (f = W/2)"
        else:
            K = read_kitti_calib_K(paths[0].parent.parent)
            K = None if K is None else geo.intrinsics_to_pixel_corners(K)
            src = ("KITTI calib.txt (P2, OpenCV pixel centres)" if K is not None
                   else "unknown (no calib.txt; give --intrinsics)")
        out.append(EvalSequence(seq.name, paths, gt, seq.rate_hz, K, src))
    return out


def check_groundtruth_positions(name: str, positions_xyz: np.ndarray) -> None:
    """Refuse a trajectory whose ground-truth positions (N, 3), m, are non-finite or absurd
    (|x| > :data:`simvo.io.midair.MAX_ABS_POSITION_M`), naming the first such frame: truncating at a
    path length would otherwise score a few frames and say nothing."""
    from simvo.io.midair import MAX_ABS_POSITION_M

    bad = np.flatnonzero(~np.all(np.isfinite(positions_xyz) & (np.abs(positions_xyz) <= MAX_ABS_POSITION_M), axis=1))
    if bad.size:
        j = int(bad[0])
        raise TrajectoryError(f"{name}: ground truth of frame {j} is non-finite or absurd "
                              f"({', '.join(f'{x:.6g}' for x in positions_xyz[j])} m; limit |x| <= {MAX_ABS_POSITION_M:g} m)")


def truncate_sequence(seq: EvalSequence, max_length_m: float | None) -> EvalSequence:
    """The prefix of ``seq`` within ``max_length_m`` of ground-truth path (first frame always kept)."""
    if max_length_m is None:
        return seq
    gt = seq.gt.truncated_at_length(max_length_m)
    return EvalSequence(seq.name, seq.image_paths[: len(gt)], gt, seq.rate_hz, seq.K, seq.K_source)


# ----------------------------------------------------------------------------- models


# LoadedModel and load_models live with the checkpoints (simvo.training.checkpoints).


def sequence_heights_m(seq: EvalSequence, cache: dict | None = None) -> np.ndarray:
    """(F,) the trajectory's camera heights above the ground from its depth view
    (:func:`simvo.data.ground_heights.ground_heights_for`; ground truth, what a ground-height model's
    translations are scaled by here), computed once per trajectory and evaluation (``cache``).

    Raises:
        FormatError: the trajectory has no depth view.
    """
    from simvo.data.ground_heights import ground_heights_for
    from simvo.data.sources import FrameSequence

    cache = {} if cache is None else cache
    key = (seq.name, len(seq.image_paths))  # a truncated trajectory is another key
    if key not in cache:
        fs = FrameSequence(seq.name, tuple(seq.image_paths), seq.gt.as_matrices(), seq.rate_hz)
        cache[key] = ground_heights_for([fs])[0]
    return cache[key]


# ----------------------------------------------------------------------------- driver


def _estimate_models(models: list[LoadedModel], seq: EvalSequence, corruptions, opts: EvaluateOptions, device,
                     log, heights: dict) -> dict[str, tuple[Trajectory, dict]]:
    """name -> (trajectory, extra info) for every model and input condition on one trajectory."""
    from simvo.inference import ImageFrames, compose_pose6, predict_pose6
    from simvo.inference.corruption import make_corruptor

    out = {}
    for lm in models:
        over_height = lm.meta.translation_target == "ground-height"
        for corruption in [None, *corruptions]:
            name = lm.name if corruption is None else f"{lm.name} [{corruption.spec}]"
            corrupt = None if corruption is None else make_corruptor(
                corruption, seq.name, seed=opts.seed, fill_rgb=tuple(lm.meta.normalization.mean_rgb))
            frames = ImageFrames(seq.image_paths, lm.preprocess, corrupt=corrupt)
            t0 = time.perf_counter()
            pose6 = predict_pose6(lm.model, frames, window=opts.window_frames, overlap=opts.overlap_frames,
                                  batch_windows=opts.batch_windows, device=device)
            if over_height:  # translation over height -> metres, with the flight's heights from its depth
                from simvo.data.ground_heights import metric_pose6

                pose6 = metric_pose6(pose6, sequence_heights_m(seq, heights), np.arange(len(pose6)))
            traj = compose_pose6(pose6, seq.gt.timestamps_s)
            dt = time.perf_counter() - t0
            out[name] = (traj, {"seconds": dt, "frames_per_second": len(seq.gt) / dt if dt > 0 else None})
            log(f"  {name}: {len(seq.gt)} frames in {dt:.1f} s ({len(seq.gt) / max(dt, 1e-9):.1f} frames/s)")
    return out


def dataset_inputs(data) -> list[Path]:
    """What an evaluation of ``data`` reads, for the output policy: its Mid-Air climate folders, or
    the folder itself (KITTI)."""
    from simvo.io import midair

    data = Path(data)
    try:
        return midair.find_climates(data) or [data]
    except SimvoError:
        return [data]


def _motion_diagnostics(models: list[LoadedModel], sequences: list[EvalSequence], opts: EvaluateOptions, device,
                        log, heights: dict) -> dict:
    """The motion-diagnostics section of the evaluation document (module docstring, step 4)."""
    from simvo.inference.diagnostics import ClipSource, DiagnosticsOptions, motion_diagnostics

    dopts = DiagnosticsOptions(clip_frames=opts.motion_clip_frames, clips_per_trajectory=opts.motion_clips_per_trajectory,
                               window_frames=opts.window_frames, overlap_frames=opts.overlap_frames,
                               batch_windows=opts.batch_windows)
    over_height = any(lm.meta.translation_target == "ground-height" for lm in models)
    sources = [ClipSource(s.name, s.image_paths, s.gt.as_matrices(), sequence_heights_m(s, heights) if over_height else None)
               for s in sequences]
    return motion_diagnostics(models, sources, dopts, device=device, log=log)




def evaluate(checkpoints: Sequence, data, out, options: EvaluateOptions | None = None,
             log: Callable[[str], None] = print, overwrite: bool = False) -> dict:
    """Run the whole evaluation and write its output folder (see the module docstring).

    Args:
        checkpoints: simvo checkpoint files (may be empty: baselines only).
        data: Mid-Air-format root or KITTI sequence folder.
        out: output folder; replaced atomically when the run completes. An existing folder must
            be an earlier evaluation that nothing was added to, or ``overwrite`` be given
            (:mod:`simvo.io.output_policy`); it may not hold or be inside the data or a checkpoint.
        options: :class:`EvaluateOptions`.
        log: progress printer.
        overwrite: replace an existing ``out`` that simvo did not write.

    Returns:
        The evaluation document (also written as ``metrics.json``).
    """
    from simvo.inference.corruption import parse_corruption
    from simvo.io.atomic import atomic_dir
    from simvo.io.output_policy import check_output, os_errors, write_folder_marker
    from simvo.report.outputs import write_overall_outputs, write_trajectory_outputs

    opts = options or EvaluateOptions()
    opts.check()
    check = check_output(out, kind=OUTPUT_KIND, folder=True, inputs=[*dataset_inputs(data), *checkpoints],
                         overwrite=overwrite)
    out = check.path
    if not checkpoints and not opts.baselines:
        raise ConfigError("nothing to evaluate: no --checkpoint and --baselines none")
    corruptions = [parse_corruption(s) for s in opts.corruptions]
    if corruptions and not checkpoints:
        raise ConfigError("--corrupt needs at least one --checkpoint (corruptions apply to the models)")
    device = resolve_device(opts.device)
    models = load_models(checkpoints, device)
    sequences = load_sequences(data, opts.intrinsics_px)
    lengths = tuple(float(x) for x in opts.lengths_m)
    notes: list[str] = []
    heights: dict = {}  # a ground-height model's flight heights, once per trajectory (sequence_heights_m)
    doc = {
        "format": DOC_FORMAT, "version": 1, "simvo_version": __version__,
        "settings": {
            "data": str(data), "window_frames": opts.window_frames, "overlap_frames": opts.overlap_frames,
            "max_length_m": opts.max_length_m, "lengths_m": list(lengths),
            "lengths_are_kitti_default": lengths == KITTI_LENGTHS_M, "step_frames": opts.step_frames,
            "align": opts.align, "rpe_delta_frames": opts.rpe_delta_frames, "baselines": list(opts.baselines),
            "classical_scale": opts.classical_scale, "classical_config": opts.classical_config.describe(),
            "corruptions": [{"spec": c.spec, "description": c.describe()} for c in corruptions],
            "device": str(device), "seed": opts.seed, "batch_windows": opts.batch_windows,
        },
        "notes": notes, "trajectories": [], "estimators": {},
    }
    for lm in models:
        if lm.meta.translation_target == "ground-height":
            notes.append(f"{lm.name} predicts translation over the height above the ground: its translations are "
                         "made metric with each flight's heights from its depth view and ground truth (an oracle "
                         "scale, as the classical baseline's; in flight the stack supplies its own height)")
    estimators = doc["estimators"]
    for lm in models:
        for c in [None, *corruptions]:
            name = lm.name if c is None else f"{lm.name} [{c.spec}]"
            estimators[name] = {"kind": "model" if c is None else "model-corrupted", "base_name": lm.name,
                                "corruption": None if c is None else c.spec, **lm.info}
    estimators.update(baseline_entries(opts.baselines, opts.classical_scale, opts.classical_config))
    used_slugs: set[str] = set()
    for name, est in estimators.items():
        slug = slugify(name)
        while slug in used_slugs or slug == "groundtruth":
            slug += "_"
        used_slugs.add(slug)
        est["slug"] = slug
        est["trajectories"] = {}

    figures: dict[str, dict[str, str]] = {}
    traj_slugs: set[str] = set()
    evaluated: list[EvalSequence] = []
    pairs_by_estimator: dict[str, list[PairErrors]] = {}
    if check.note:
        log(check.note)
    with os_errors(f"--out {out}"), atomic_dir(out) as tmp:
        for k, full in enumerate(sequences):
            seq = truncate_sequence(full, opts.max_length_m)
            slug = slugify(seq.name)
            while slug in traj_slugs:
                slug += "_"
            traj_slugs.add(slug)
            entry = {"name": seq.name, "slug": slug, "num_frames": len(seq.gt), "num_frames_total": len(full.gt),
                     "rate_hz": seq.rate_hz, "path_length_m": float(seq.gt.path_lengths_m()[-1]),
                     "step_frames": opts.step_frames or default_step_frames(seq.rate_hz), "intrinsics": seq.K_source}
            log(f"[{k + 1}/{len(sequences)}] {seq.name}: {len(seq.gt)} frames, {entry['path_length_m']:.1f} m")
            if len(seq.gt) < 2:
                notes.append(f"{seq.name}: fewer than 2 frames after truncation, skipped")
                continue
            estimates = _estimate_models(models, seq, corruptions, opts, device, log, heights)
            found, baseline_notes = run_baselines(
                seq.image_paths, seq.K, seq.gt.as_matrices(), seq.gt.timestamps_s, baselines=opts.baselines,
                classical_scale=opts.classical_scale, classical_config=opts.classical_config, log=log)
            estimates.update(found)
            notes += [f"{seq.name}: {n}" for n in baseline_notes]
            for name, (traj, extra) in estimates.items():
                m = trajectory_metrics(seq.gt.as_matrices(), traj.as_matrices(), rate_hz=seq.rate_hz,
                                       lengths_m=lengths, step_frames=opts.step_frames, align=opts.align,
                                       rpe_delta_frames=opts.rpe_delta_frames)
                pairs_by_estimator.setdefault(name, []).append(pair_errors(seq.gt.as_matrices(), traj.as_matrices()))
                m["extra"] = extra
                estimators[name]["trajectories"][seq.name] = m
            figures[seq.name], files = write_trajectory_outputs(
                tmp, entry, seq.gt, {n: t for n, (t, _) in estimates.items()}, estimators, lengths_m=lengths,
                plots=opts.plots, rerun=opts.rerun, image_paths=seq.image_paths, K=seq.K)
            entry["groundtruth_files"] = files.pop("groundtruth")
            for name, rel in files.items():
                estimators[name]["trajectories"][seq.name]["pose_files"] = rel
            if opts.rerun:
                entry["rerun"] = f"rerun/{slug}.rrd"
            doc["trajectories"].append(entry)
            evaluated.append(seq)
        if not doc["trajectories"]:
            raise TrajectoryError(f"{data}: no trajectory with at least 2 frames to evaluate")
        for name, est in estimators.items():
            est["mean"], est["per_length"], est["pooled"] = summarize_estimator(est["trajectories"], lengths)
            est["pairs"] = pool_pair_errors(pairs_by_estimator.get(name, [])).summary()
        longest_m = max(t["path_length_m"] for t in doc["trajectories"])
        if longest_m <= min(lengths):
            msg = (f"no trajectory is longer than the shortest drift segment ({min(lengths):g} m; the longest has "
                   f"{longest_m:.1f} m): there are no drift figures - give shorter --lengths, e.g. "
                   f"{','.join(f'{longest_m * f:.2g}' for f in (0.2, 0.4, 0.6, 0.8))}")
            notes.append(msg)
            log(f"note: {msg}")
        if opts.motion_clip_frames is not None:
            doc["motion_diagnostics"] = _motion_diagnostics(models, evaluated, opts, device, log, heights)
        write_overall_outputs(tmp, doc, figures, plots=opts.plots)
        write_folder_marker(tmp, OUTPUT_KIND)
    log(f"wrote {out}/report.md and {out}/metrics.json")
    return doc
