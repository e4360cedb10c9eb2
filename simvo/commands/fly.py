"""``simvo fly [MISSION]``: fly a mission closed-loop on the onboard estimate and report the outcome;
``simvo fly --suite``: fly every mission of ``flights/missions/`` from several jittered starts."""

from __future__ import annotations

from simvo.commands.argtypes import nonnegative_float, nonnegative_int, positive_int, seed_list

NAME = "fly"
HELP = ("fly a mission (flights/missions/) with VO as the only navigation source; report success and errors "
        "(--suite: every mission from several jittered starts, a success table)")


def add_arguments(p) -> None:
    p.add_argument("mission", nargs="?", default="ci_small_hop",
                   help="mission name under flights/missions/ or a YAML path (with --suite: ignored)")
    p.add_argument("--checkpoint", default=None,
                   help="VO checkpoint for --nav vo / vo_tilt (default: the shipped model/ci/selfattention_small.pt)")
    p.add_argument("--nav", dest="nav_source", choices=("vo", "vo_tilt", "vio", "groundtruth", "noisy"), default="vo",
                   help="navigation source fused by the flight stack: the learned VO's motion (vo; vo_tilt is the "
                        "same); the classical front end's directions with the IMU's scale (vio); ground truth "
                        "(privileged, bypasses the stack); or simulated odometry that drifts in time (noisy)")
    p.add_argument("--fault", default=None,
                   help="inject faults into the nav source: NAME[:VALUE] (scale, latency, dropout, diverge, jump, "
                        "freeze; simvo/flight/faults.py); with --suite a comma-separated list gives a table of "
                        "success under each fault beside the fault-free suite (suite_faults.md)")
    p.add_argument("--resolution", type=positive_int, default=128, help="onboard camera size in pixels")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the jittered start and the sensor noise (one mission)")
    p.add_argument("--jitter", type=nonnegative_float, default=None,
                   help="true start displaced up to this many metres per axis, unknown to the drone "
                        "(default 0, or 0.5 with --suite)")
    p.add_argument("--suite", action="store_true", help="fly every mission of flights/missions/ (or --missions)")
    p.add_argument("--missions", default=None, help="with --suite: comma-separated mission names")
    p.add_argument("--seeds", type=seed_list, default=(0, 1, 2), help="with --suite: seeds of the starts (default 0,1,2)")
    p.add_argument("--out", default="fly_out", help="folder for report.json and path.png (suite: suite.json, suite.md)")
    p.add_argument("--record", default=None, help="also write the flown episodes as Mid-Air trajectories under DIR")
    p.add_argument("--record-depth", action="store_true",
                   help="with --record: also record each frame's range depth (for `simvo stats --flow`)")
    p.add_argument("--flow", action="store_true",
                   help="with --suite: give each mission's optical flow per frame pair (one more ground-truth flight "
                        "per mission, depth rendered), so missions in sub-pixel flow are marked")
    p.add_argument("--rerun", default=None, help="write a rerun recording (.rrd) of the flight (one mission)")
    p.add_argument("--quiet", action="store_true")


def _run_suite(args) -> int:
    from pathlib import Path

    from simvo.jobs.fly import fly_suite, write_suite

    from simvo.flight.faults import parse_fault
    from simvo.io.atomic import atomic_write_text
    from simvo.jobs.fly import fault_table_md

    jitter = 0.5 if args.jitter is None else args.jitter
    missions = [m for m in args.missions.split(",") if m] if args.missions else None
    faults = [parse_fault(f) for f in args.fault.split(",") if f] if args.fault else []
    kw = dict(seeds=args.seeds, start_jitter_m=jitter, nav_source=args.nav_source, checkpoint=args.checkpoint,
              show_progress=not args.quiet, resolution_px=args.resolution)
    rows, reports = fly_suite(missions, measure_flow=args.flow, record_dir=args.record,
                              record_depth=args.record_depth, **kw)
    out = Path(args.out)
    table, _ = write_suite(out, rows, reports, nav_source=args.nav_source, checkpoint=args.checkpoint, seeds=args.seeds,
                           start_jitter_m=jitter, resolution_px=args.resolution)
    print(table, end="")
    print(f"wrote {out / 'suite.json'} and {out / 'suite.md'}")
    if faults:
        results = [("none", rows)]
        for f in faults:
            f_rows, f_reports = fly_suite(missions, fault=f, **kw)
            write_suite(out / f"fault_{f.label.replace(':', '_')}", f_rows, f_reports, nav_source=args.nav_source,
                        checkpoint=args.checkpoint, seeds=args.seeds, start_jitter_m=jitter,
                        resolution_px=args.resolution)
            results.append((f.label, f_rows))
        ftable = fault_table_md(results, nav_source=args.nav_source)
        atomic_write_text(out / "suite_faults.md", ftable)
        print(ftable, end="")
        print(f"wrote {out / 'suite_faults.md'}")
    return 0 if all(r.successes == r.runs for r in rows) else 1


def run(args) -> int:
    import json
    from pathlib import Path

    from simvo.errors import ConfigError

    if args.record_depth and not args.record:
        raise ConfigError("--record-depth needs --record DIR")
    if args.flow and not args.suite:
        raise ConfigError("--flow is a --suite option (one mission: `simvo fly M --record DIR --record-depth`, "
                          "then `simvo stats --data DIR --flow-only`)")
    if args.suite:
        return _run_suite(args)
    from simvo.jobs.fly import fly_mission, plot_flight
    from simvo.io.atomic import atomic_write_text

    report = fly_mission(args.mission, nav_source=args.nav_source, checkpoint=args.checkpoint, seed=args.seed,
                         record_dir=args.record, record_depth=args.record_depth, rerun_path=args.rerun,
                         show_progress=not args.quiet, fault=args.fault,
                         resolution_px=args.resolution, start_jitter_m=args.jitter or 0.0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "report.json", json.dumps(report.summary(), indent=2) + "\n")
    plot_flight(report, out / "path.png")
    s = report.summary()
    print(f"{s['mission']} on {s['nav_source']}: {'SUCCESS' if s['success'] else 'FAILED (' + s['reason'] + ')'} "
          f"after {s['time_s']:.1f} s; final true error {s['final_true_error_m']:.2f} m; "
          f"nav error {s['final_nav_error_m']:.2f} m over {s['distance_flown_m']:.1f} m "
          f"({100 * s['nav_error_per_distance']:.1f}% of distance)")
    print(f"wrote {out / 'report.json'} and {out / 'path.png'}" + (f"; recorded {s['recorded']}" if s["recorded"] else ""))
    return 0 if report.success else 1
