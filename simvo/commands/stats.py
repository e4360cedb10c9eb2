"""``simvo stats``: per-channel mean/std of a dataset's frames (stored with the data), and the
per-pair optical-flow distribution the network must read (``--flow``)."""

from __future__ import annotations

from simvo.commands.argtypes import deprecated_alias, output_option, positive_int, widths_px

NAME = "stats"
#: Output-policy kind of the --json file.
JSON_KIND = "flow-stats"
HELP = ("compute per-channel RGB mean/std of a dataset (stored as <data>/simvo_stats.json); with --flow, the "
        "per-pair optical-flow distribution at the network input sizes")
DESCRIPTION = (HELP + ". The dataset is a folder of Mid-Air climate folders (as `simvo generate` writes) or a "
               "KITTI odometry folder; `simvo train` normalises its inputs with these numbers. --flow computes, for "
               "every consecutive frame pair of every flight with a depth view, the exact optical flow from the "
               "rendered depth and the ground-truth motion, and prints the 10th/50th/90th percentiles over pairs of "
               "the per-pair median flow (total, translational part, rotational part) in pixels at each --input-size.")


def add_arguments(parser) -> None:
    parser.add_argument("--data", default="data", help="dataset root (Mid-Air climates or KITTI sequences)")
    parser.add_argument("--every", type=positive_int, default=1, metavar="N", help="use every N-th frame of each trajectory")
    deprecated_alias(parser, "--stride", "--every", dest="every", type=positive_int)
    parser.add_argument("--threads", type=positive_int, default=4, help="image decoding threads")
    deprecated_alias(parser, "--workers", "--threads", dest="threads", type=positive_int)
    parser.add_argument("--flow", action="store_true",
                        help="also report the per-pair optical-flow distribution (needs a depth view)")
    parser.add_argument("--flow-only", action="store_true", help="only the flow report (no RGB stats, nothing written)")
    parser.add_argument("--input-size", type=widths_px, default="64,128", metavar="PX,PX",
                        help="network input widths (square, 90 degree field of view) to give the flow at")
    parser.add_argument("--flow-every", type=positive_int, default=1, metavar="N", help="flow: every N-th frame pair")
    deprecated_alias(parser, "--flow-stride", "--flow-every", dest="flow_every", type=positive_int)
    parser.add_argument("--depth-kind", choices=("z", "range"), default="range",
                        help="what the depth PNGs hold: range (Euclidean range, Mid-Air's definition and what simvo "
                             "writes) or z (planar z-depth, simvo datasets written before the range change)")
    output_option(parser, "--json", kind="flow-stats", folder=False, default=None, metavar="FILE",
                  help="also write the flow figures as JSON (a new file, or one simvo wrote; never inside --data)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a --json file, or a <data>/simvo_stats.json, that simvo did not write")


def run(args) -> int:
    from simvo.errors import ConfigError

    from simvo.commands.argtypes import check_threads
    from simvo.io.output_policy import check_output, os_errors, write_file_marker

    if args.every < 1 or args.flow_every < 1:
        raise ConfigError(f"--every and --flow-every must be >= 1, got {args.every}, {args.flow_every}")
    check_threads(args.threads, "--threads")
    if args.json and not (args.flow or args.flow_only):
        raise ConfigError("--json writes the flow figures: it needs --flow or --flow-only")
    if args.json:  # checked before any frame is read
        json_check = check_output(args.json, kind=JSON_KIND, folder=False, inputs=[args.data],
                                  overwrite=args.overwrite, what="--json")
        if json_check.note:
            print(json_check.note)
    if not args.flow_only:
        from simvo.data.normalization import check_stats_file

        check_stats_file(args.data, overwrite=args.overwrite)
    if not args.flow_only:
        from simvo.data.normalization import compute_stats, save_stats
        from simvo.data.sources import discover_sequences

        seqs = discover_sequences(args.data)
        paths = [p for s in seqs for p in s.image_paths[:: args.every]]
        norm, frames, pixels = compute_stats(paths, workers=args.threads, progress=True)
        with os_errors(f"{args.data}/simvo_stats.json"):
            path = save_stats(args.data, norm, frames, pixels, frame_stride=args.every, sequences=len(seqs),
                              overwrite=args.overwrite)
        mean = ", ".join(f"{v:.4f}" for v in norm.mean_rgb)
        std = ", ".join(f"{v:.4f}" for v in norm.std_rgb)
        print(f"{len(seqs)} trajectories, {frames} frames: mean RGB [{mean}], std RGB [{std}] (0..1 units) -> {path}")
    if args.flow or args.flow_only:
        import json
        from pathlib import Path

        from simvo.data.flow_stats import dataset_flow_stats, format_flow_stats
        from simvo.io.atomic import atomic_write_text

        doc = dataset_flow_stats(args.data, input_widths_px=args.input_size, pair_stride=args.flow_every,
                                 depth_kind=args.depth_kind)
        if not doc["trajectories"] and args.flow_only:  # nothing asked for can be given
            raise ConfigError(format_flow_stats(doc).replace("optical flow: no depth", f"--flow-only: {args.data} has no depth"))
        if not doc["trajectories"]:  # the RGB stats, the main product, were written: say why there is no flow
            print(format_flow_stats(doc))
            return 0
        print(format_flow_stats(doc))
        if args.json:
            with os_errors(f"--json {args.json}"):
                atomic_write_text(Path(args.json), json.dumps(doc, indent=2) + "\n")
                write_file_marker(args.json, JSON_KIND)
    return 0
