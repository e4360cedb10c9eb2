"""``simvo metrics GT EST``: KITTI drift, ATE and RPE of an estimated trajectory.

Reads two KITTI pose files (12 columns, frame by frame, equal length required) or two TUM files
(8 columns, paired by nearest timestamp within ``--max-time-diff``), truncates both at
``--max-length`` metres of ground-truth path (the paper: 1,000 m), and prints a table or JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from simvo.commands.argtypes import deprecated_alias, lengths_m, positive_float, positive_int, rate_hz

NAME = "metrics"
HELP = "KITTI drift (t_rel, r_rel), ATE and RPE of an estimated trajectory against ground truth"
DESCRIPTION = (
    "Evaluate an estimated trajectory against its ground truth. KITTI drift is computed exactly as "
    "the KITTI devkit (lengths 100..800 m, no alignment); ATE and RPE follow evo's definitions after "
    "aligning the estimate (--align). KITTI files (12 columns) must have one line per frame and equal "
    "length; TUM files (8 columns) are paired by nearest timestamp within --max-time-diff seconds."
)

_FORMAT_BY_COLUMNS = {12: "kitti", 8: "tum"}
#: Largest ground-truth translation accepted, metres (10,000 km: far beyond any scene - Mid-Air flights
#: are 4-6 km, KITTI sequences under 5 km). An estimate may diverge further: its figures become null.
MAX_GT_TRANSLATION_M = 1e7


def _max_length(text: str) -> float | None:
    """``--max-length`` value: metres > 0, or 0 / none / off to disable."""
    if text.strip().lower() in ("none", "off", "0", "0.0"):
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres or 'none', got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"max length must be > 0 metres (or 'none'), got {text!r}")
    return value


def add_arguments(parser) -> None:
    parser.add_argument("gt", type=Path, metavar="GT", help="ground-truth pose file (KITTI or TUM)")
    parser.add_argument("est", type=Path, metavar="EST", help="estimated pose file, same format as GT")
    parser.add_argument("--format", choices=("auto", "kitti", "tum"), default="auto",
                        help="file format; auto picks by column count (12 = KITTI, 8 = TUM)")
    parser.add_argument("--segment-every", type=positive_int, default=argparse.SUPPRESS, metavar="N",
                        help="KITTI drift: a segment starts every N-th frame (default: one second of frames, "
                             "round(rate), i.e. 10 at 10 Hz like the devkit, 25 at 25 Hz)")
    deprecated_alias(parser, "--step", "--segment-every", dest="segment_every", type=positive_int, metavar="N")
    parser.add_argument("--rate", type=rate_hz, default=argparse.SUPPRESS,
                        help="frame rate in Hz (default: KITTI files: from times.txt beside GT, as simvo "
                             "evaluate writes it, else 10; TUM: 1 / median time step)")
    parser.add_argument("--lengths", type=lengths_m, default="100,200,300,400,500,600,700,800", metavar="M,M,...",
                        help="KITTI drift segment lengths in metres (the devkit's, as simvo evaluate --lengths)")
    parser.add_argument("--align", choices=("se3", "sim3", "none"), default="se3",
                        help="alignment of the estimate before ATE/RPE (Umeyama on positions). se3 suits "
                             "metric-scale estimates such as the learned VO models here; use sim3 for "
                             "scale-free monocular estimates. KITTI drift is never aligned (devkit)")
    parser.add_argument("--max-length", type=_max_length, default=1000.0, metavar="METRES",
                        help="truncate both trajectories at this ground-truth path length like the paper; "
                             "0 or 'none' disables")
    parser.add_argument("--rpe-delta", type=positive_int, default=1, metavar="FRAMES",
                        help="RPE: frame step between the poses of a pair (consecutive pairs, like evo_rpe)")
    parser.add_argument("--max-time-diff", type=positive_float, default=0.01, metavar="SECONDS",
                        help="TUM: largest timestamp difference accepted when pairing poses")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--segments", action="store_true",
                        help="with --json: include every (start, length) drift segment")


def _kitti_rate(args, num_frames: int) -> tuple[float, str]:
    """The frame rate of KITTI pose files: --rate, else ``times.txt`` beside GT (KITTI's own file,
    which ``simvo evaluate`` writes beside its pose files), else KITTI's 10 Hz."""
    import numpy as np

    from simvo.errors import FormatError
    from simvo.io.poses import KITTI_TIMES_FILE, read_kitti_times

    given = getattr(args, "rate", None)
    if given:
        return given, f"{num_frames} frames at {given:g} Hz (--rate)"
    times = args.gt.parent / KITTI_TIMES_FILE
    if times.is_file():
        t_s = read_kitti_times(times)
        if len(t_s) != num_frames or num_frames < 2 or not np.all(np.diff(t_s) > 0):
            raise FormatError(f"{times}: {len(t_s)} increasing timestamps needed for the {num_frames} poses of {args.gt}")
        rate_hz = float(1.0 / np.median(np.diff(t_s)))
        return rate_hz, f"{num_frames} frames at {rate_hz:g} Hz ({times.name} beside GT)"
    return 10.0, f"{num_frames} frames at 10 Hz (KITTI's rate; no {KITTI_TIMES_FILE} beside GT, --rate to change)"


def _sniff_format(path: Path) -> str:
    """'kitti' or 'tum' by the column count of the first data line of a pose file."""
    from simvo.errors import FormatError

    if not path.is_file():
        raise FormatError(f"pose file not found: {path}")
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            ncols = len(s.replace(",", " ").split())
            if ncols not in _FORMAT_BY_COLUMNS:
                raise FormatError(
                    f"{path}:{lineno}: {ncols} columns; expected 12 (KITTI) or 8 (TUM: t x y z qx qy qz qw)"
                )
            return _FORMAT_BY_COLUMNS[ncols]
    raise FormatError(f"{path}: no poses in file")


def _load_pair(args):
    """(T_gt, T_est, fmt, rate_hz, note): matched (N, 4, 4) stacks and how they were paired."""
    import numpy as np

    from simvo.errors import FormatError
    from simvo.io.poses import read_kitti_matrices, read_tum_trajectory
    from simvo.metrics import as_pose_stack, associate_timestamps
    from simvo.metrics._poses import check_same_length

    fmt_gt = _sniff_format(args.gt) if args.format == "auto" else args.format
    fmt_est = _sniff_format(args.est) if args.format == "auto" else args.format
    if fmt_gt != fmt_est:
        raise FormatError(f"GT {args.gt} is a {fmt_gt.upper()} file but EST {args.est} is {fmt_est.upper()}")
    if fmt_gt == "kitti":
        # raw matrices, as the devkit reads them (no re-orthonormalisation)
        T_gt = _bounded_gt(as_pose_stack(read_kitti_matrices(args.gt), str(args.gt)), args.gt)
        T_est = as_pose_stack(read_kitti_matrices(args.est), str(args.est))
        check_same_length(T_gt, T_est)
        rate_hz, note = _kitti_rate(args, len(T_gt))
        return T_gt, T_est, "kitti", rate_hz, note
    traj_gt = read_tum_trajectory(args.gt)
    _bounded_gt(traj_gt.as_matrices(), args.gt)
    traj_est = read_tum_trajectory(args.est)
    idx_gt, idx_est = associate_timestamps(traj_gt.timestamps_s, traj_est.timestamps_s,
                                           max_diff_s=args.max_time_diff)
    if idx_gt.size < 2:
        raise FormatError(f"only {idx_gt.size} pose of {args.gt} and {args.est} could be paired by timestamp")
    t_s = traj_gt.timestamps_s[idx_gt]
    rate_hz = getattr(args, "rate", None) or float(1.0 / np.median(np.diff(t_s)))
    note = (f"{idx_gt.size} poses paired by timestamp (of {len(traj_gt)} GT, {len(traj_est)} EST; "
            f"within {args.max_time_diff} s)")
    return traj_gt.as_matrices()[idx_gt], traj_est.as_matrices()[idx_est], "tum", rate_hz, note


def _bounded_gt(T_gt, path):
    """``T_gt`` when every translation is within :data:`MAX_GT_TRANSLATION_M`, else one line naming the frame."""
    import numpy as np

    from simvo.errors import FormatError

    norms = np.abs(np.asarray(T_gt)[:, :3, 3]).max(axis=1)
    bad = np.flatnonzero(~(norms <= MAX_GT_TRANSLATION_M))
    if bad.size:
        i = int(bad[0])
        raise FormatError(f"GT {path}: pose {i} has a translation of {norms[i]:.3g} m, beyond the limit of "
                          f"{MAX_GT_TRANSLATION_M:g} m (no scene is that large; is it the right file?)")
    return T_gt


def _finite_or_none(x):
    return None if x is None or not math.isfinite(x) else float(x)


def evaluate(args) -> dict:
    """All figures of ``simvo metrics`` as a JSON-ready dict (NaN becomes None)."""
    from simvo.metrics import ate, default_step_frames, kitti_drift, rpe, truncate_at_path_length

    T_gt, T_est, fmt, rate_hz, note = _load_pair(args)
    num_total = len(T_gt)
    T_gt, T_est = truncate_at_path_length(T_gt, T_est, args.max_length)
    step = getattr(args, "segment_every", None) or default_step_frames(rate_hz)
    drift = kitti_drift(T_gt, T_est, lengths_m=args.lengths, step_frames=step, rate_hz=rate_hz)
    abs_err = ate(T_gt, T_est, align=args.align)
    rel_err = rpe(T_gt, T_est, delta_frames=args.rpe_delta, align=args.align)
    out = {
        "gt": str(args.gt),
        "est": str(args.est),
        "format": fmt,
        "pairing": note,
        "num_poses": len(T_gt),
        "num_poses_before_truncation": num_total,
        "max_length_m": args.max_length,
        "path_length_m": drift.path_length_m,
        "rate_hz": rate_hz,
        "step_frames": step,
        "num_segments": len(drift.segments),
        "t_rel_percent": _finite_or_none(drift.t_rel_percent),
        "r_rel_deg_per_100m": _finite_or_none(drift.r_rel_deg_per_100m),
        "t_rel_fraction": _finite_or_none(drift.t_rel_fraction),
        "r_rel_rad_per_m": _finite_or_none(drift.r_rel_rad_per_m),
        "per_length": {
            f"{length:g}": None if ld is None else {
                "num_segments": ld.num_segments,
                "t_rel_percent": ld.t_err_percent,
                "r_rel_deg_per_100m": ld.r_err_deg_per_100m,
                "t_err_fraction": ld.t_err_fraction,
                "r_err_rad_per_m": ld.r_err_rad_per_m,
            }
            for length, ld in drift.per_length.items()
        },
        "align": args.align,
        "align_scale": abs_err.transform.scale,
        "ate_trans_m": abs_err.trans_rmse_m,
        "ate_rot_deg": abs_err.rot_rmse_deg,
        "rpe_delta_frames": args.rpe_delta,
        "rpe_num_pairs": int(rel_err.pairs.shape[0]),
        "rpe_trans_m": rel_err.trans_rmse_m,
        "rpe_rot_deg": rel_err.rot_rmse_deg,
    }
    if getattr(args, "segments", False):
        s = drift.segments
        out["segments"] = [
            {"first_frame": int(f), "last_frame": int(last), "length_m": float(length),
             "t_err_fraction": float(t), "r_err_rad_per_m": float(r), "speed_m_per_s": float(v)}
            for f, last, length, t, r, v in zip(s.first_frame, s.last_frame, s.length_m,
                                                s.t_err_fraction, s.r_err_rad_per_m, s.speed_m_per_s)
        ]
    return out


def format_table(res: dict) -> str:
    """The human-readable report of :func:`evaluate`'s dict."""
    trunc = "off" if res["max_length_m"] is None else f"{res['max_length_m']:g} m"
    lines = [
        f"GT   {res['gt']}",
        f"EST  {res['est']}",
        f"{res['format'].upper()}: {res['pairing']}; evaluated {res['num_poses']} poses at {res['rate_hz']:g} Hz, "
        f"ground-truth path {res['path_length_m']:.1f} m (truncation {trunc})",
        "",
        f"KITTI drift (devkit; segment starts every {res['step_frames']} frames, no alignment)",
        f"  {'length [m]':>10}  {'segments':>8}  {'t_rel [%]':>9}  {'r_rel [deg/100m]':>16}",
    ]
    for length, row in res["per_length"].items():
        if row is None:
            lines.append(f"  {length:>10}  {0:>8}  {'-':>9}  {'-':>16}")
        else:
            lines.append(f"  {length:>10}  {row['num_segments']:>8}  {row['t_rel_percent']:>9.3f}  "
                         f"{row['r_rel_deg_per_100m']:>16.3f}")
    if res["t_rel_percent"] is None:
        lines.append(f"  {'overall':>10}  {0:>8}  {'n/a':>9}  {'n/a':>16}  (path shorter than the shortest length)")
    else:
        lines.append(f"  {'overall':>10}  {res['num_segments']:>8}  {res['t_rel_percent']:>9.3f}  "
                     f"{res['r_rel_deg_per_100m']:>16.3f}")
    scale = f", scale {res['align_scale']:.4f}" if res["align"] == "sim3" else ""
    lines += [
        "",
        f"ATE after {res['align']} alignment{scale} (RMSE over {res['num_poses']} poses)",
        f"  translation  {res['ate_trans_m']:.4f} m",
        f"  rotation     {res['ate_rot_deg']:.4f} deg",
        f"RPE, delta {res['rpe_delta_frames']} frame(s) (RMSE over {res['rpe_num_pairs']} pairs)",
        f"  translation  {res['rpe_trans_m']:.4f} m",
        f"  rotation     {res['rpe_rot_deg']:.4f} deg",
    ]
    return "\n".join(lines)


def _json_finite(obj, where: str = "") -> tuple[object, list[str]]:
    """``obj`` with every NaN or infinity replaced by None (JSON has neither), and where they were."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None, [where or "value"]
    if isinstance(obj, dict):
        out, bad = {}, []
        for k, v in obj.items():
            out[k], b = _json_finite(v, f"{where}.{k}" if where else str(k))
            bad += b
        return out, bad
    if isinstance(obj, (list, tuple)):
        pairs = [_json_finite(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        return [p[0] for p in pairs], [b for p in pairs for b in p[1]]
    return obj, []


def run(args) -> int:
    res = evaluate(args)
    if args.json:
        res, bad = _json_finite(res)
        if bad:
            print(f"simvo metrics: note: {', '.join(bad[:4])}{' ...' if len(bad) > 4 else ''} not finite (the estimate "
                  "diverged); written as null", file=sys.stderr)
        print(json.dumps(res, indent=1, allow_nan=False))
    else:
        print(format_table(res))
    return 0
