"""``simvo stats``: per-channel mean/std of a dataset's frames, stored with the data."""

from __future__ import annotations

NAME = "stats"
HELP = "compute per-channel RGB mean/std of a dataset and store them as <data>/simvo_stats.json"
DESCRIPTION = (HELP + ". The dataset is a folder of Mid-Air climate folders (as `simvo generate` writes) or a "
               "KITTI odometry folder; `simvo train` normalises its inputs with these numbers.")


def add_arguments(parser) -> None:
    parser.add_argument("--data", default="data", help="dataset root (Mid-Air climates or KITTI sequences)")
    parser.add_argument("--stride", type=int, default=1, help="use every N-th frame of each trajectory")
    parser.add_argument("--workers", type=int, default=4, help="decoding threads")


def run(args) -> int:
    from simvo.data.normalization import compute_stats, save_stats
    from simvo.data.sources import discover_sequences
    from simvo.errors import ConfigError

    if args.stride < 1:
        raise ConfigError(f"--stride must be >= 1, got {args.stride}")
    seqs = discover_sequences(args.data)
    paths = [p for s in seqs for p in s.image_paths[:: args.stride]]
    norm, frames, pixels = compute_stats(paths, workers=args.workers, progress=True)
    path = save_stats(args.data, norm, frames, pixels, frame_stride=args.stride, sequences=len(seqs))
    mean = ", ".join(f"{v:.4f}" for v in norm.mean_rgb)
    std = ", ".join(f"{v:.4f}" for v in norm.std_rgb)
    print(f"{len(seqs)} trajectories, {frames} frames: mean RGB [{mean}], std RGB [{std}] (0..1 units) -> {path}")
    return 0
