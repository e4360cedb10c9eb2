"""Which motions a VO model gets right, on motion flights (issue 14: "which motions fail").

    simvo motion-breakdown EVAL_DIR DATA [--json FILE]     (or python -m simvo.jobs.motion_breakdown ...)

``EVAL_DIR`` is a ``simvo evaluate`` output (``poses/<slug>/<Estimator>.kitti.txt`` beside
``groundtruth.kitti.txt``) of the Mid-Air-format ``DATA``. Every trajectory of ``DATA`` flown as a
motion flight (``type: motions``, its spec and seed recorded with it) is planned again from that
spec and seed, which gives the primitive (hover, yaw, climb, descend, forward, backward, sideways,
turn) flown at each frame pair: frame j is the reference at ``j / camera rate`` s (generate's
frame rows), a pair takes the primitive at its midpoint, and the smoothing's rest at both ends
is labelled ``rest``. The estimators' per-pair motions are then scored per primitive
(:mod:`simvo.metrics.motion_breakdown`). A trajectory whose spec changed since it was rendered
(digest mismatch) is refused with one line: its labels would be another flight's.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from simvo.errors import ConfigError, FormatError
from simvo.rates import MIDAIR_CAMERA_RATE_HZ


def primitive_labels(climate_dir: Path, name: str, num_frames: int, _cache: dict | None = None) -> list | None:
    """The primitive flown at each of the ``num_frames - 1`` pairs of trajectory ``name``, or None
    when it is not a motion flight (or records no flight)."""
    from simvo.io import midair
    from simvo.sim.flight_spec import MotionFlight, flight_spec_digest, load_flight_spec
    from simvo.sim.planner import plan_reference
    from simvo.sim.scene import build_scene

    cache = {} if _cache is None else _cache  # scenes and climate settings, shared over calls
    key = ("settings", str(climate_dir))
    if key not in cache:
        cache[key] = midair.read_settings(climate_dir)
    dataset, flights = cache[key]
    flight = flights.get(name)
    if not flight or "flight" not in flight:
        return None
    try:
        spec = load_flight_spec(flight["flight"])
    except ConfigError:
        return None  # a flight spec not shipped here
    if not isinstance(spec, MotionFlight):
        return None
    if flight.get("flight_spec_sha256") and flight_spec_digest(flight["flight"]) != flight["flight_spec_sha256"]:
        raise ConfigError(f"{climate_dir}/{name}: flight {flight['flight']!r} changed since it was rendered "
                          "(spec digest differs): its primitives cannot be planned again")
    scene_name = (dataset or {}).get("scene") or spec.scene
    if scene_name not in cache:
        cache[scene_name] = build_scene(scene_name, render_size=(16, 16))
    ref = plan_reference(spec, scene=cache[scene_name], seed=int(flight["seed"]))
    rate = float((dataset or {}).get("camera_rate_hz") or MIDAIR_CAMERA_RATE_HZ)
    mid_s = (np.arange(num_frames - 1) + 0.5) / rate
    labels = []
    for t in mid_s:
        hit = [n for n, a, b in ref.primitives if a <= t < b]
        labels.append(hit[0] if hit else "rest")
    return labels


def breakdown_of_evaluation(eval_dir, data_root) -> dict:
    """``estimator -> motion -> figures`` pooled over the motion flights of ``data_root``
    (:func:`simvo.metrics.motion_breakdown.motion_breakdown`), with ``"trajectories"`` listing those used."""
    from simvo.io import midair
    from simvo.io.poses import read_kitti_matrices
    from simvo.metrics.motion_breakdown import motion_breakdown, pair_motions, pool

    eval_dir, data_root = Path(eval_dir), Path(data_root)
    poses_dir = eval_dir / "poses"
    if not poses_dir.is_dir():
        raise FormatError(f"{eval_dir}: no poses/ folder (not a `simvo evaluate` output)")
    parts: dict[str, list] = {}
    used, cache = [], {}
    for climate_dir in midair.find_climates(data_root):
        rel = climate_dir.relative_to(data_root).as_posix() if climate_dir != data_root else climate_dir.name
        with midair.open_climate(climate_dir) as climate:
            names = [t.name for t in climate.trajectories()]
        for name in names:
            slug = f"{rel}/{name}".replace("/", "_")
            folder = poses_dir / slug
            gt_file = folder / "groundtruth.kitti.txt"
            if not gt_file.is_file():
                continue
            T_gt = read_kitti_matrices(gt_file)
            labels = primitive_labels(climate_dir, name, len(T_gt), cache)
            if labels is None:
                continue
            used.append(f"{rel}/{name}")
            true6 = pair_motions(T_gt)
            for f in sorted(folder.glob("*.kitti.txt")):
                est = f.name[: -len(".kitti.txt")]
                if est == "groundtruth":
                    continue
                T = read_kitti_matrices(f)
                if len(T) != len(T_gt):
                    raise FormatError(f"{f}: {len(T)} poses for {len(T_gt)} ground-truth frames")
                parts.setdefault(est, []).append((true6, pair_motions(T), labels))
    if not used:
        raise ConfigError(f"{data_root}: no motion flights (type: motions) with poses in {poses_dir}")
    out = {est: motion_breakdown(*pool(p)) for est, p in parts.items()}
    return {"trajectories": used, "estimators": out}


#: Output-policy kind of the --json file.
JSON_KIND = "motion-breakdown"


def run_breakdown(eval_dir, data, json_path=None, overwrite: bool = False) -> int:
    """``simvo motion-breakdown``: print the per-motion tables; with ``json_path`` also write them (the
    output policy applies: never into the evaluation or a climate folder read, a file simvo wrote or
    ``overwrite``). Returns the exit code."""
    from simvo.io import midair
    from simvo.io.atomic import atomic_write_text
    from simvo.io.output_policy import check_output, os_errors, write_file_marker
    from simvo.metrics.motion_breakdown import breakdown_table

    if json_path is not None:  # before anything is read
        climates = midair.find_climates(data) if Path(data).is_dir() else []
        check = check_output(json_path, kind=JSON_KIND, folder=False, inputs=[eval_dir, *climates],
                             overwrite=overwrite, what="--json")
        if check.note:
            print(check.note)
    doc = breakdown_of_evaluation(eval_dir, data)
    print(f"per-motion figures over {len(doc['trajectories'])} motion flights (camera axes: x right, y down, "
          "z forward; uncentred correlations):")
    for est, rows in doc["estimators"].items():
        print(f"\n{est}\n" + breakdown_table(rows))
    if json_path is not None:
        with os_errors(f"--json {json_path}"):
            atomic_write_text(Path(json_path), json.dumps(doc, indent=2) + "\n")
            write_file_marker(json_path, JSON_KIND)
    return 0


def add_arguments(p) -> None:
    """The options of ``simvo motion-breakdown`` / ``python -m simvo.jobs.motion_breakdown``."""
    from simvo.io.output_policy import output_option

    p.add_argument("eval_dir", metavar="EVAL_DIR", help="a `simvo evaluate` output folder")
    p.add_argument("data", metavar="DATA", help="the Mid-Air-format data it evaluated")
    output_option(p, "--json", kind=JSON_KIND, folder=False, default=None, metavar="FILE",
                  help="also write the figures as JSON")
    p.add_argument("--overwrite", action="store_true", help="replace a --json file that simvo did not write")


def run(args) -> int:
    return run_breakdown(args.eval_dir, args.data, args.json, overwrite=args.overwrite)


def main(argv=None) -> int:
    """``python -m simvo.jobs.motion_breakdown [ARGS]``, the same as ``simvo motion-breakdown [ARGS]``."""
    import argparse

    from simvo.errors import debug_requested, run_reporting

    p = argparse.ArgumentParser(prog="python -m simvo.jobs.motion_breakdown", description=__doc__.splitlines()[0])
    add_arguments(p)
    p.add_argument("--debug", action="store_true", help="show the traceback of an error (or SIMVO_DEBUG=1)")
    args = p.parse_args(argv)
    return run_reporting(lambda: run(args), debug=debug_requested(args.debug), prog="motion_breakdown")


if __name__ == "__main__":
    sys.exit(main())
