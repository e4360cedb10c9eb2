"""``simvo evaluate``: trained models and baselines on whole trajectories -> poses, metrics.json, report.md.

A thin layer over :func:`simvo.jobs.evaluate.evaluate`; see that module for the output folder.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from simvo.commands.argtypes import PathList, deprecated_alias, device_option, lengths_m, nonnegative_int, positive_int
from simvo.commands.metrics import _max_length

NAME = "evaluate"
HELP = "evaluate checkpoints and baselines on trajectories: KITTI drift, ATE, RPE, plots, report.md"
DESCRIPTION = (
    "Run each --checkpoint over every trajectory of --data (a Mid-Air-format root: all climates and "
    "trajectories; or a KITTI odometry sequence folder) with the paper's overlapping sliding window, run the "
    "baselines (zero motion; classical OpenCV VO), and write to --out: KITTI and TUM pose files of every "
    "estimate and the ground truth, metrics.json (KITTI drift, ATE, RPE per trajectory and means), report.md "
    "with Table 1/2 style tables, trajectory and drift plots, the motion diagnostics (each model on static, reversed "
    "and stride-2 clips beside the zero-motion and mean-motion predictors), and with --rerun-per-trajectory a rerun "
    "recording per trajectory."
)


def _baselines(text: str) -> tuple[str, ...]:
    from simvo.baselines.runner import BASELINES

    if text.strip().lower() in ("none", ""):
        return ()
    vals = tuple(dict.fromkeys(v.strip().lower() for v in text.split(",") if v.strip()))
    bad = [v for v in vals if v not in BASELINES]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown baseline(s) {', '.join(bad)}; choose from {', '.join(BASELINES)} "
                                         "or none")
    return vals


def _intrinsics(text: str) -> tuple[float, float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4 or vals[0] <= 0 or vals[1] <= 0 or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected FX,FY,CX,CY in pixels (fx, fy > 0), got {text!r}")
    return vals  # type: ignore[return-value]


def _clip_frames(text: str) -> int | None:
    if text.strip().lower() in ("0", "none"):
        return None
    n = positive_int(text)
    if n < 2:
        raise argparse.ArgumentTypeError(f"a clip needs at least 2 frames, got {text!r}")
    return n


def add_arguments(parser) -> None:
    from simvo.io.output_policy import output_option

    parser.add_argument("--checkpoint", type=Path, action=PathList, default=argparse.SUPPRESS, metavar="CKPT",
                        help="simvo checkpoint(s) to evaluate, several models side by side (none: baselines only)")
    parser.add_argument("--data", type=Path, required=True, default=argparse.SUPPRESS, metavar="DIR",
                        help="Mid-Air-format root (every climate and trajectory) or KITTI sequence folder")
    output_option(parser, "--out", kind="evaluation", folder=True, type=Path, required=True, default=argparse.SUPPRESS,
                  metavar="DIR", help="output folder (written atomically at the end; must be new, empty or an earlier "
                                      "simvo evaluation that nothing was added to)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing --out folder that simvo did not write (never the data)")
    parser.add_argument("--window", type=positive_int, default=30, metavar="FRAMES", help="sliding-window length")
    parser.add_argument("--overlap", type=positive_int, default=15, metavar="FRAMES",
                        help="frames shared by consecutive windows (1 .. window-1)")
    parser.add_argument("--max-length", type=_max_length, default=1000.0, metavar="METRES",
                        help="truncate trajectories at this ground-truth path length (paper: 1000); 0/none disables")
    parser.add_argument("--lengths", type=lengths_m, default="100,200,300,400,500,600,700,800", metavar="M,M,...",
                        help="KITTI drift segment lengths in metres (the devkit's; short synthetic flights need e.g. "
                             "10,20,30,40,50 - the report states which were used)")
    parser.add_argument("--segment-every", type=positive_int, default=argparse.SUPPRESS, metavar="N",
                        help="a KITTI drift segment starts every N-th frame (default: one second of frames, 25 at 25 Hz)")
    deprecated_alias(parser, "--step", "--segment-every", dest="segment_every", type=positive_int, metavar="N")
    parser.add_argument("--align", choices=("se3", "sim3"), default="se3",
                        help="alignment before ATE/RPE (se3 for metric-scale models; drift is never aligned)")
    parser.add_argument("--rpe-delta", type=positive_int, default=1, metavar="FRAMES", help="RPE frame step")
    parser.add_argument("--baselines", type=_baselines, default="zero,classical", metavar="LIST",
                        help="comma-separated baselines: zero, classical, or none")
    parser.add_argument("--classical-scale", choices=("oracle", "sim3"), default="oracle",
                        help="classical VO scale: per-step ground-truth step length (oracle, the common practice) or "
                             "one global Sim(3) scale")
    parser.add_argument("--intrinsics", type=_intrinsics, default=argparse.SUPPRESS, metavar="FX,FY,CX,CY",
                        help="camera intrinsics in pixels at native resolution for the classical baseline, OpenCV's "
                             "convention (pixel centres at integers, as calibration tools give them; default: Mid-Air "
                             "90 degree FOV, f = W/2; KITTI calib.txt P2)")
    parser.add_argument("--corrupt", action=PathList, default=argparse.SUPPRESS, metavar="SPEC",
                        help="also evaluate the models on corrupted inputs (extra rows), one SPEC each: 'train' (the "
                             "training augmentation) or e.g. 'brightness=0.3,contrast=0.3,saturation=0.3,holes=0.5'")
    parser.add_argument("--rerun-per-trajectory", action="store_true",
                        help="also write a rerun recording per trajectory, OUT/rerun/<trajectory>.rrd (a --rerun of "
                             "the other commands names one .rrd file)")
    deprecated_alias(parser, "--rerun", "--rerun-per-trajectory", dest="rerun_per_trajectory", flag=True)
    parser.add_argument("--no-plots", dest="plots", action="store_false", default=argparse.SUPPRESS,
                        help="skip the PNG figures (written by default)")
    parser.add_argument("--batch-windows", type=positive_int, default=8, metavar="N",
                        help="windows per forward pass")
    device_option(parser)
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the input corruptions")
    parser.add_argument("--motion-clips", type=_clip_frames, default=60, metavar="FRAMES",
                        help="motion diagnostics: frames per static / reversed / stride-2 clip cut from the "
                             "trajectories (0 or none: no diagnostics)")
    parser.add_argument("--motion-clips-per-trajectory", type=positive_int, default=3, metavar="N",
                        help="motion-diagnostic clips cut from each trajectory")


def run(args) -> int:
    from simvo.jobs.evaluate import EvaluateOptions, evaluate

    opts = EvaluateOptions(
        window_frames=args.window, overlap_frames=args.overlap, max_length_m=args.max_length,
        lengths_m=args.lengths, step_frames=getattr(args, "segment_every", None), align=args.align,
        rpe_delta_frames=args.rpe_delta, baselines=args.baselines, classical_scale=args.classical_scale,
        intrinsics_px=getattr(args, "intrinsics", None), corruptions=tuple(getattr(args, "corrupt", ())),
        rerun=args.rerun_per_trajectory, plots=getattr(args, "plots", True), batch_windows=args.batch_windows, device=args.device,
        seed=args.seed, motion_clip_frames=args.motion_clips,
        motion_clips_per_trajectory=args.motion_clips_per_trajectory,
    )
    doc = evaluate(getattr(args, "checkpoint", []), args.data, args.out, opts, overwrite=args.overwrite)
    print()
    for name, est in doc["estimators"].items():
        m = est["mean"]

        def f(v, d=2):
            return "-" if v is None else f"{v:.{d}f}"

        print(f"{name:>40}: t_rel {f(m['t_rel_percent'])} %  r_rel {f(m['r_rel_deg_per_100m'])} deg/100m  "
              f"ATE {f(m['ate_trans_m'], 3)} m  ({m['num_trajectories']} trajectories)")
    diag = doc.get("motion_diagnostics")
    if diag is not None:
        from simvo.metrics.motion_diagnostics import format_figure

        print(diag.get("note") or f"motion diagnostics ({len(diag['clips'])} clips of {diag['settings']['clip_frames']} "
                                   "frames; targets: static <= 0.10, reversed >= 0.8, stride 2 in 1.6-2.4):")
        for name, fig in diag["estimators"].items():
            print(f"{name:>40}: static/moving {format_figure(fig['static_fraction'], '.3f')}  reversed corr "
                  f"{format_figure(fig['reversed_corr_translation'], '.3f')}  stride-2 ratio "
                  f"{format_figure(fig['stride2_ratio'], '.3f')}")
    return 0
