"""``simvo view``: a rerun recording (.rrd) of a dataset folder."""

from __future__ import annotations

from simvo.commands.argtypes import positive_int

NAME = "view"
HELP = "write a rerun recording (.rrd) of a Mid-Air-format dataset: images, depth, ground-truth path and camera"


def add_arguments(p) -> None:
    p.add_argument("path", help="dataset root or one <Scene>/<climate> folder")
    from simvo.io.output_policy import output_option

    output_option(p, "--out", kind="view-recording", folder=False, default=None,
                   help="output .rrd (default: <path>/view.rrd, or <climate>_view.rrd beside a climate folder); "
                        "open it with `rerun FILE`")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --out file that simvo did not write (never a file of the dataset)")
    p.add_argument("--trajectory", default=None, help="only this trajectory, e.g. trajectory_0000")
    p.add_argument("--max-frames", type=positive_int, default=None, help="at most this many frames per trajectory")
    p.add_argument("--every", type=positive_int, default=1, metavar="N", help="log every N-th frame")
    p.add_argument("--spawn", action="store_true", help="open a rerun viewer instead of writing a file (needs a display)")


def run(args) -> int:
    from simvo.jobs.view import record_dataset

    out = record_dataset(args.path, args.out, trajectory=args.trajectory, max_frames=args.max_frames,
                         every=max(1, args.every), spawn=args.spawn, overwrite=args.overwrite)
    if out is not None:
        print(f"wrote {out} (open it with: rerun {out})")
    return 0
