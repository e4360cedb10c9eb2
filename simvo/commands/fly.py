"""``simvo fly [MISSION]``: fly a mission closed-loop on the onboard estimate and report the outcome;
``simvo fly --suite``: fly every mission of ``flights/missions/`` from several jittered starts."""

from __future__ import annotations

from simvo.commands.argtypes import (name_list, nonnegative_float, nonnegative_int, output_option, positive_int, resolution_px,
                                     seed_list)

NAME = "fly"
#: Output-policy kinds: the report folder and the rerun recording.
REPORT_KIND = "fly-report"
RECORDING_KIND = "fly-recording"
REPORT_FILES = ("report.json", "path.png")
SUITE_FILES = ("suite.json", "suite.md", "suite_faults.md")
HELP = ("fly a mission (flights/missions/) on the flight stack's own estimate (--nav); report success and errors "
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
    p.add_argument("--fault", type=name_list, default=None, metavar="NAME[:VALUE],...",
                   help="inject faults into the nav source: NAME[:VALUE] (scale, latency, dropout, diverge, jump, "
                        "freeze; simvo/flight/faults.py); with --suite a comma-separated list gives a table of "
                        "success under each fault beside the fault-free suite (suite_faults.md)")
    p.add_argument("--resolution", type=resolution_px, default=128, help="onboard camera size in pixels (16..4096)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the jittered start and the sensor noise (one mission)")
    p.add_argument("--jitter", type=nonnegative_float, default=None,
                   help="true start displaced up to this many metres per axis, unknown to the drone "
                        "(default 0, or 0.5 with --suite)")
    p.add_argument("--suite", action="store_true", help="fly every mission of flights/missions/ (or --missions)")
    p.add_argument("--missions", type=name_list, default=None, metavar="NAME,NAME,...",
                   help="with --suite: comma-separated mission names")
    p.add_argument("--seeds", type=seed_list, default="0,1,2", metavar="N,N,...", help="with --suite: seeds of the starts")
    output_option(p, "--out", kind=REPORT_KIND, folder=True, default="fly_out",
                  help="folder for report.json and path.png (suite: suite.json, suite.md): new, empty or simvo's")
    output_option(p, "--record", kind="dataset", folder=True, policy="dataset", default=None, metavar="DIR",
                  help="also write the flown episodes as Mid-Air trajectories under DIR")
    p.add_argument("--record-depth", action="store_true",
                   help="with --record: also record each frame's range depth (for `simvo stats --flow`)")
    p.add_argument("--flow", action="store_true",
                   help="with --suite: give each mission's optical flow per frame pair (one more ground-truth flight "
                        "per mission, depth rendered), so missions in sub-pixel flow are marked")
    output_option(p, "--rerun", kind=RECORDING_KIND, folder=False, default=None, metavar="FILE.rrd",
                  help="write a rerun recording (.rrd) of the flight (one mission)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an --out folder or --rerun file that simvo did not write (never an input)")
    p.add_argument("--quiet", action="store_true")


def _check_outputs(args) -> list:
    """The output policy for --out, --rerun and --record, before anything is flown; returns the notes."""
    from simvo.errors import ConfigError
    from simvo.io.output_policy import check_dataset_root, check_output, is_within, resolved
    from simvo.resources import data_dir

    mission = None if args.suite or not str(args.mission).endswith((".yaml", ".yml")) else args.mission
    inputs = [args.checkpoint or data_dir("model") / "ci" / "selfattention_small.pt", mission]
    notes = [check_output(args.out, kind=REPORT_KIND, folder=True, inputs=inputs, overwrite=args.overwrite).note]
    if args.rerun is not None:
        if args.suite:
            raise ConfigError("--rerun records one mission; it is not a --suite option")
        if is_within(resolved(args.rerun), resolved(args.out)):
            raise ConfigError(f"--rerun {args.rerun} is inside --out {args.out}; give it a path outside the report folder")
        notes.append(check_output(args.rerun, kind=RECORDING_KIND, folder=False, inputs=inputs,
                                  overwrite=args.overwrite, what="--rerun").note)
    if args.record is not None:
        rec, out = resolved(args.record), resolved(args.out)
        if is_within(rec, out) or is_within(out, rec):
            raise ConfigError(f"--record {args.record} and --out {args.out} overlap; give them separate folders")
        if args.rerun is not None and is_within(resolved(args.rerun), rec):
            raise ConfigError(f"--rerun {args.rerun} is inside --record {args.record}")
        check_dataset_root(args.record, "--record", inputs=inputs)
    return [n for n in notes if n]


def _run_suite(args) -> int:
    from pathlib import Path

    from simvo.flight.faults import parse_fault
    from simvo.io.atomic import atomic_write_text
    from simvo.io.output_policy import claim_folder, os_errors
    from simvo.jobs.fly import fault_table_md, fly_suite, write_suite

    jitter = 0.5 if args.jitter is None else args.jitter
    missions = list(args.missions) if args.missions else None
    faults = [parse_fault(f) for f in args.fault] if args.fault else []
    kw = dict(seeds=args.seeds, start_jitter_m=jitter, nav_source=args.nav_source, checkpoint=args.checkpoint,
              show_progress=not args.quiet, resolution_px=args.resolution)
    rows, reports = fly_suite(missions, measure_flow=args.flow, record_dir=args.record,
                              record_depth=args.record_depth, **kw)
    out = Path(args.out)
    with os_errors(f"--out {out}"):
        claim_folder(out, REPORT_KIND, files=SUITE_FILES)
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
        with os_errors(f"--out {out}"):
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
    if args.fault and len(args.fault) > 1 and not args.suite:
        raise ConfigError(f"--fault {','.join(args.fault)}: one mission flies one fault; a list is a --suite option")
    if args.flow and not args.suite:
        raise ConfigError("--flow is a --suite option (one mission: `simvo fly M --record DIR --record-depth`, "
                          "then `simvo stats --data DIR --flow-only`)")
    for note in _check_outputs(args):
        print(note)
    if args.suite:
        return _run_suite(args)
    from simvo.io.atomic import atomic_write_text
    from simvo.io.output_policy import claim_folder, os_errors, write_file_marker
    from simvo.jobs.fly import fly_mission, plot_flight

    report = fly_mission(args.mission, nav_source=args.nav_source, checkpoint=args.checkpoint, seed=args.seed,
                         record_dir=args.record, record_depth=args.record_depth, rerun_path=args.rerun,
                         show_progress=not args.quiet, fault=args.fault[0] if args.fault else None,
                         resolution_px=args.resolution, start_jitter_m=args.jitter or 0.0)
    if args.rerun is not None:
        with os_errors(f"--rerun {args.rerun}"):
            write_file_marker(args.rerun, RECORDING_KIND)
    out = Path(args.out)
    with os_errors(f"--out {out}"):
        claim_folder(out, REPORT_KIND, files=REPORT_FILES)
        atomic_write_text(out / "report.json", json.dumps(report.summary(), indent=2) + "\n")
        plot_flight(report, out / "path.png")
    s = report.summary()
    print(f"{s['mission']} on {s['nav_source']}: {'SUCCESS' if s['success'] else 'FAILED (' + s['reason'] + ')'} "
          f"after {s['time_s']:.1f} s; final true error {s['final_true_error_m']:.2f} m; "
          f"nav error {s['final_nav_error_m']:.2f} m over {s['distance_flown_m']:.1f} m "
          f"({100 * s['nav_error_per_distance']:.1f}% of distance)")
    print(f"wrote {out / 'report.json'} and {out / 'path.png'}" + (f"; recorded {s['recorded']}" if s["recorded"] else ""))
    return 0 if report.success else 1
