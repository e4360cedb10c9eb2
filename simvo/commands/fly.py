"""``simvo fly MISSION``: fly a mission closed-loop on the VO estimate and report the outcome."""

from __future__ import annotations

NAME = "fly"
HELP = "fly a mission (flights/missions/) with VO as the only navigation state; report success and errors"


def add_arguments(p) -> None:
    p.add_argument("mission", nargs="?", default="ci_small_hop", help="mission name under flights/missions/ or a YAML path")
    p.add_argument("--checkpoint", default=None, help="VO checkpoint (needed for --nav vo and vo_tilt)")
    p.add_argument("--nav", dest="nav_source", choices=("vo", "vo_tilt", "groundtruth", "noisy"), default="vo",
                   help="navigation source: the VO engine; VO with the onboard attitude estimate's roll and pitch; "
                        "ground truth; or ground truth with odometry-like drift")
    p.add_argument("--resolution", type=int, default=128, help="onboard camera size in pixels")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="fly_out", help="folder for report.json and path.png")
    p.add_argument("--record", default=None, help="also write the flown episode as a Mid-Air trajectory under DIR")
    p.add_argument("--rerun", default=None, help="write a rerun recording (.rrd) of the flight")
    p.add_argument("--quiet", action="store_true")


def run(args) -> int:
    import json
    from pathlib import Path

    from simvo.fly import fly_mission, plot_flight
    from simvo.io.atomic import atomic_write_text

    report = fly_mission(args.mission, nav_source=args.nav_source, checkpoint=args.checkpoint, seed=args.seed,
                         record_dir=args.record, rerun_path=args.rerun, show_progress=not args.quiet,
                         resolution_px=args.resolution)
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
