"""``simvo merge``: join the datasets of ``generate --shard i/N`` (one per host) into one."""

from __future__ import annotations

NAME = "merge"
HELP = "merge the shard datasets of 'generate --shard i/N' (each its own --out) into one dataset OUT"
DESCRIPTION = (
    "Check that the shards are of one generate job (same plan and N, every shard once and complete, the same "
    "settings in each climate folder, no trajectory twice), then write one self-contained dataset at OUT: built in "
    ".OUT.merging beside it and renamed when complete, so OUT appears whole or not at all. A killed merge resumes "
    "when rerun with the same shards. The shards are only read."
)


def add_arguments(p) -> None:
    p.add_argument("out", metavar="OUT", help="the merged dataset root (new, empty, or an earlier simvo merge)")
    p.add_argument("shards", metavar="SHARD", nargs="+", help="each shard's dataset root (its generate --out)")
    p.add_argument("--link", action="store_true",
                   help="hard-link the image files instead of copying them (same file system; no extra space)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing OUT that simvo did not write")


def run(args) -> int:
    from simvo.io.midair.merge import merge
    from simvo.io.output_policy import os_errors

    with os_errors(f"OUT {args.out}"):
        merge(args.out, args.shards, link=args.link, overwrite=args.overwrite)
    return 0
