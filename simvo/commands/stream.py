"""``simvo stream``: real-time VO on a video file, image folder, Mid-Air trajectory, camera or network stream.

A thin layer over :mod:`simvo.stream` (sources, the cached engine, sinks, the reader loop).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from simvo.commands.argtypes import (check_threads, deprecated_alias, device_option, nonnegative_float, nonnegative_int, positive_float,
                                     positive_int, rate_hz)
from simvo.rates import MIDAIR_CAMERA_RATE_HZ

NAME = "stream"
HELP = "real-time VO on a video file, image folder, Mid-Air trajectory, camera or network stream -> JSON lines"
DESCRIPTION = (
    "Read SOURCE frame by frame (a video file; an image folder; a Mid-Air climate folder with --trajectory, or "
    "<climate>/trajectory_XXXX; a camera index; or a udp:// rtsp:// http(s):// HLS stream), run the checkpoint's "
    "model with the paper's overlapping sliding window - the same windows as 'simvo evaluate' (and the same poses "
    "with --precision fp32), each frame pair encoded once - and write one JSON line per frame (index, timestamp_s, position_xyz, quat_wxyz in "
    "the first camera's KITTI frame, the motion pose6 [theta_y, theta_x, theta_z, t_x, t_y, t_z]) to --out. Final "
    "poses come when the window owning them completes: in batches of window-overlap frames (15 with 30/15, up to "
    "14 frames = 0.56 s late at 25 fps); --emit provisional adds an immediate per-frame estimate. Live fps and "
    "latency go to stderr. A stalled network stream is reopened up to --retries times, then the run ends cleanly "
    "with every pose so far written (exit 0); a source that cannot be opened at all is an error (exit 2), and so is "
    "one that ends in error - an unreadable, missing or truncated image or video, or no frame at all - after "
    "every pose so far is written (exit 2). An existing --out or --rerun file is replaced only when simvo wrote it "
    "(or with --overwrite), never when it is an input."
)


def add_arguments(parser) -> None:
    from simvo.stream.precision import PRECISIONS
    from simvo.stream.runner import DROP_POLICIES

    parser.add_argument("source", metavar="SOURCE",
                        help="video file, image folder, Mid-Air climate folder (+ --trajectory) or "
                             "<climate>/trajectory_XXXX, camera index (0), or udp:// rtsp:// http(s):// URL")
    parser.add_argument("--checkpoint", type=Path, required=True, default=argparse.SUPPRESS, metavar="CKPT",
                        help="simvo checkpoint (simvo train)")
    parser.add_argument("--trajectory", default=None, metavar="NAME",
                        help="Mid-Air trajectory inside a climate folder (trajectory_0000)")
    from simvo.io.output_policy import output_option

    output_option(parser, "--out", kind="stream-poses", folder=False, default="-", metavar="FILE|udp://HOST:PORT|-",
                        help="where the JSON lines go: a file, a UDP address or - for stdout")
    parser.add_argument("--format", dest="pose_format", choices=("jsonl", "tum", "kitti"), default="jsonl",
                        help="--out file format: jsonl (every field, one JSON object per pose), tum (t tx ty tz qx qy qz "
                             "qw per final pose) or kitti (12 numbers per final pose): the files evo reads "
                             "(evo_ape tum / kitti)")
    output_option(parser, "--rerun", kind="stream-recording", folder=False, default=None, metavar="FILE.rrd",
                  help="also write a rerun recording")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing --out / --rerun file that simvo did not write (never an input)")
    parser.add_argument("--window", type=positive_int, default=30, metavar="FRAMES", help="sliding-window length")
    parser.add_argument("--overlap", type=positive_int, default=15, metavar="FRAMES",
                        help="frames shared by consecutive windows (1 .. window-1)")
    parser.add_argument("--emit", choices=("final", "provisional"), default="final",
                        help="final: only final poses (identical to simvo evaluate); provisional: also an immediate "
                             "estimate of every new frame from its partial window (final=false), one extra head pass "
                             "per frame")
    parser.add_argument("--precision", choices=PRECISIONS, default="auto",
                        help="auto (default): bf16 on CPUs with native bfloat16 (avx512_bf16/amx_bf16) and GPUs "
                             "that support it, else int8 on CPUs with VNNI/AMX int8, else fp32 (the pick is logged); "
                             "fp32: exact, the poses of simvo evaluate; bf16: encoder, "
                             "projections and head in bfloat16, recurrences fp32 (fast only with native bf16); "
                             "int8: dynamic quantisation of the Linear layers; int8-static: the encoder's "
                             "convolutions statically quantised (PT2E, needs torchao: pip install 'simvo[int8]'), "
                             "calibrated on the stream's first window, which waits 10-30 s for it")
    parser.add_argument("--channels-last", action="store_true",
                        help="NHWC encoder weights and inputs (GPU / --compile; the CPU kernels are always NHWC)")
    parser.add_argument("--compile", action="store_true", help="torch.compile the encoder (slow first frame)")
    parser.add_argument("--pair-batch", type=positive_int, default=8, metavar="N",
                        help="most frame pairs per encoder call when frames are already waiting (inference is "
                             "behind, e.g. a file); a stream that inference keeps up with is encoded pair by pair. "
                             "Poses do not depend on it; --compile uses 1")
    parser.add_argument("--max-frames", type=positive_int, default=None, metavar="N", help="stop after N frames")
    parser.add_argument("--drop-policy", choices=DROP_POLICIES, default="auto",
                        help="when inference falls behind: none (wait), oldest (keep the latest frames), newest; "
                             "auto picks none for files and folders, oldest for cameras and network streams")
    parser.add_argument("--queue", type=positive_int, default=16, metavar="FRAMES",
                        help="frames buffered between the reader thread and inference")
    parser.add_argument("--timeout", type=positive_float, default=5.0, metavar="S",
                        help="network/camera: seconds without a frame before the stream counts as stalled")
    parser.add_argument("--retries", type=nonnegative_int, default=3, metavar="N",
                        help="network/camera: reconnect attempts after a stall before the run ends")
    parser.add_argument("--rate", type=rate_hz, default=MIDAIR_CAMERA_RATE_HZ, metavar="HZ",
                        help="frame rate of an image folder (timestamps); videos and streams carry their own")
    deprecated_alias(parser, "--fps", "--rate", dest="rate", type=rate_hz, metavar="HZ")
    parser.add_argument("--stats-interval", type=nonnegative_float, default=2.0, metavar="S",
                        help="seconds between live fps/latency lines on stderr (0: none)")
    parser.add_argument("--threads", type=positive_int, default=None, metavar="N",
                        help="torch CPU threads (default: one fewer than the CPUs this process may use, at least "
                             "1: the reader thread decodes on the remaining one; on a 2-core machine one torch "
                             "thread measured faster than two, see BENCHMARKS.md)")
    device_option(parser)


def run(args) -> int:
    from simvo.stream.threads import bounded_openmp_spin, default_threads

    check_threads(args.threads, "--threads")  # before anything starts: 100,000 threads crash torch
    bounded_openmp_spin()
    import torch

    from simvo.models.devices import resolve_device
    from simvo.stream.engine import StreamingEngine, emission_note
    from simvo.stream.precision import PrecisionConfig, precision_warnings
    from simvo.stream.runner import run_stream
    from simvo.io.output_policy import check_output
    from simvo.stream.sinks import RECORDING_KIND, RerunSink, open_pose_sink
    from simvo.stream.sources import open_source
    from simvo.training.checkpoints import frame_preprocessor, load_model

    def log(msg: str) -> None:
        print(f"simvo stream: {msg}", file=sys.stderr, flush=True)

    torch.set_num_threads(args.threads or default_threads())
    from simvo.inference import check_window

    check_window(args.window, args.overlap)
    cfg = PrecisionConfig(args.precision, channels_last=args.channels_last, compile=args.compile)
    source = open_source(args.source, trajectory=args.trajectory, rate_hz=args.rate, timeout_s=args.timeout,
                         retries=args.retries, log=log)
    device = resolve_device(args.device)
    model, meta = load_model(args.checkpoint, device=device)
    if meta.translation_target == "ground-height":
        from simvo.errors import ConfigError

        raise ConfigError(f"{args.checkpoint} predicts translation over the height above the ground, and a video "
                          "stream carries no height: fly it (`simvo fly`, the flight stack scales it by its own "
                          "height) or evaluate it (`simvo evaluate`, heights from the flights' depth)")
    preprocess = frame_preprocessor(meta)

    engine = StreamingEngine(model, window=args.window, overlap=args.overlap, emit=args.emit, precision=cfg,
                             pair_batch=args.pair_batch)
    inputs = (*source.inputs, args.checkpoint)
    if args.rerun is not None:
        inputs_rerun = inputs + ((args.out,) if str(args.out) != "-" and "://" not in str(args.out) else ())
        check_output(args.rerun, kind=RECORDING_KIND, folder=False, inputs=inputs_rerun, overwrite=args.overwrite,
                     what="--rerun")  # both outputs are checked before either is opened
    sinks = [open_pose_sink(args.out, inputs=inputs, overwrite=args.overwrite, log=log, pose_format=args.pose_format)]
    if args.rerun is not None:
        try:
            sinks.append(RerunSink(args.rerun, recording_name=source.description, inputs=inputs_rerun,
                                   overwrite=args.overwrite, log=log))
        except BaseException:
            sinks[0].close()
            raise
    log(f"{source.description} -> {sinks[0].description}; {type(model).__name__} ({meta.preset.name}, {meta.preset.input_size_wh[0]}x{meta.preset.input_size_wh[1]}), "
        f"window {args.window} / overlap {args.overlap}, {cfg.describe()}, emit {args.emit}")
    log(emission_note(args.window, args.overlap, source.rate_hz or MIDAIR_CAMERA_RATE_HZ))
    if cfg.precision == "auto":
        from simvo.stream.precision import auto_precision

        log(f"precision auto -> {engine.precision.describe()} ({auto_precision(device)[1]})")
        cfg = engine.precision
    for note in precision_warnings(cfg):
        log(f"note: {note}")
    try:
        summary = run_stream(source, engine, sinks, preprocess=preprocess, drop_policy=args.drop_policy,
                             queue_size=args.queue, max_frames=args.max_frames, stats_interval_s=args.stats_interval,
                             log=log)
    finally:
        for sink in sinks:
            sink.close()
    log(summary.line())
    if summary.interrupted:
        return 130
    if summary.failed:
        print(f"simvo: error: {source.description}: the stream ended in error ({summary.end_reason}); "
              f"the {summary.poses_written} final poses read before it are written to {sinks[0].description}",
              file=sys.stderr)
        return 2
    return 0
