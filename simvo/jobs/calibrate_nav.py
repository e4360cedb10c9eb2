"""Measure a learned VO's per-pair noise on validation flights, for the flight stack's filter.

``python -m simvo.jobs.calibrate_nav --checkpoint CK --data VAL`` runs the checkpoint on every
flight of ``VAL`` through the same streaming engine the closed loop uses (provisional poses, one
frame at a time, :class:`simvo.stream.tracker.EngineTracker`), compares each consecutive
relative pose with the ground truth and writes the RMS errors per camera axis beside the
checkpoint (``NAME.nav_noise.json``, :mod:`simvo.flight.calibration`). A checkpoint trained on translation
over height (``--translation-target ground-height``) is compared in heights: its translation over
:data:`~simvo.data.ground_heights.GROUND_HEIGHT_UNIT_M`, the truth's over the earlier frame's height above the
ground (from the flights' depth), so ``VAL`` needs a depth view.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def calibrate_nav(checkpoint, data, *, max_frames: int | None = None, show_progress: bool = True):
    """Returns ``(MotionNoise, pairs)`` measured on every flight under ``data``."""
    from tqdm import tqdm

    from simvo import geometry as geo
    from simvo.data.sources import discover_sequences
    from simvo.errors import ConfigError
    from simvo.flight.calibration import motion_noise_from_pairs
    from simvo.data.ground_heights import GROUND_HEIGHT_UNIT_M, ground_heights_for, over_height_factors
    from simvo.io.images import read_color
    from simvo.stream.tracker import EngineTracker
    from simvo.training.checkpoints import checkpoint_translation_target

    seqs = discover_sequences(data)
    if not seqs:
        raise ConfigError(f"{data}: no flights to calibrate on")
    over_height = checkpoint_translation_target(checkpoint) == "ground-height"
    heights = ground_heights_for(seqs) if over_height else [None] * len(seqs)
    est, gt = [], []
    for seq, h in zip(tqdm(seqs, desc="calibrate", disable=not show_progress), heights):
        tracker = EngineTracker(checkpoint, camera_rate_hz=seq.rate_hz)
        n = seq.num_frames if max_frames is None else min(seq.num_frames, max_frames)
        P_prev = tracker.push(read_color(seq.image_paths[0]))
        for i in range(1, n):
            P = tracker.push(read_color(seq.image_paths[i]))
            e, g = geo.se3_relative(P_prev, P), geo.se3_relative(seq.T_w_cam[i - 1], seq.T_w_cam[i])
            if over_height:  # both in heights above the ground of frame i - 1
                e[:3, 3] /= GROUND_HEIGHT_UNIT_M
                g[:3, 3] *= over_height_factors(h, [i - 1])[0] / GROUND_HEIGHT_UNIT_M
            est.append(e)
            gt.append(g)
            P_prev = P
    return motion_noise_from_pairs(np.stack(est), np.stack(gt), "height" if over_height else "m"), len(est)


def main(argv=None) -> int:
    from simvo.errors import SimvoError
    from simvo.flight.calibration import write_motion_noise

    p = argparse.ArgumentParser(prog="python -m simvo.jobs.calibrate_nav", description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True, help="a VO checkpoint (.pt)")
    p.add_argument("--data", required=True, help="validation flights (a Mid-Air-format folder)")
    p.add_argument("--max-frames", type=int, default=None, help="frames per flight at most")
    a = p.parse_args(argv)
    try:
        noise, pairs = calibrate_nav(a.checkpoint, a.data, max_frames=a.max_frames)
        path = write_motion_noise(a.checkpoint, noise, measured_on=str(a.data), pairs=pairs)
    except SimvoError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    unit = "m" if noise.translation_unit == "m" else "heights above the ground"
    print(f"translation sigma per pair ({unit}, camera x/y/z): {', '.join(f'{v:.4f}' for v in noise.translation_sigma_m)}; "
          f"rotation sigma {np.degrees(noise.rotation_sigma_rad):.3f} deg; {pairs} pairs -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
