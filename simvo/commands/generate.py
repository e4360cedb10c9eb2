"""``simvo generate``: fly planned flights in a MuJoCo scene and write a Mid-Air-format dataset."""

from __future__ import annotations

from simvo.commands.argtypes import PathList, deprecated_alias, name_list, nonnegative_int, positive_int, resolution_px

NAME = "generate"
HELP = "render synthetic flights into a Mid-Air-format dataset (default: a short ci_small flight into ./data)"
DESCRIPTION = (
    "Fly planned flights with the physically simulated quadrotor, render them off-screen and write "
    "<out>/<Scene>/<climate>/sensor_records.hdf5 plus image folders in the Mid-Air layout. Re-running "
    "skips trajectories that are complete (their image files all there: count and size) and re-renders "
    "the others, saying why; a killed run leaves nothing half-written. When a run completes each "
    "sensor_records.hdf5 is self-contained (every trajectory inline, as Mid-Air's). A folder keeps the "
    "settings it was written with: adding other settings (resolution, views, quality, flight) is an error."
)


def add_arguments(p) -> None:
    p.add_argument("--scene", default=None,
                   help="scene name under scenes/ (ci_small, outdoor, urban); default: the scene the flight specs "
                        "name, else ci_small. A spec written for another scene is an error")
    p.add_argument("--flight", dest="flights", action=PathList, default=None, metavar="SPEC",
                   help="flight spec name(s) under flights/ or YAML path(s) (default: the scene's own flight: "
                        "ci_small_short, outdoor_survey, urban_canyon)")
    p.add_argument("--climates", type=name_list, default="sunny", metavar="NAME,NAME,...",
                   help="comma-separated Mid-Air climates: sunny,sunset,foggy,cloudy and seasons spring,fall,winter")
    deprecated_alias(p, "--conditions", "--climates", dest="climates", type=name_list)
    p.add_argument("--seasons", type=name_list, default=None, metavar="NAME,NAME,...",
                   help="comma-separated season climates to add (spring,fall,winter)")
    p.add_argument("--resolution", type=resolution_px, default=256,
                   help="square image size in pixels, 16..4096 (Mid-Air: 1024)")
    p.add_argument("--quality", choices=("full", "fast"), default="full",
                   help="full: the scene's shadows and multisampling (Mid-Air look); fast: neither (outdoor ~4x faster)")
    p.add_argument("--views", type=name_list, default="color_left,depth,segmentation", metavar="NAME,NAME,...",
                   help="comma-separated views, or 'all' (adds color_right, color_down, normals, stereo_disparity, stereo_occlusion)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of flight i is seed + i (random flights, sensor noise)")
    p.add_argument("--count", type=positive_int, default=1, help="flights per flight spec (random specs draw a new path each)")
    from simvo.io.output_policy import output_option

    output_option(p, "--out", kind="dataset", folder=True, policy="dataset", default="data",
                  help="dataset root (added to; nothing simvo did not write is replaced)")
    p.add_argument("--jobs", type=positive_int, default=1, help="parallel processes (one trajectory each)")
    deprecated_alias(p, "--workers", "--jobs", dest="jobs", type=positive_int)
    p.add_argument("--shard", default=None, help="i/N: only this share of the job list, for N hosts each writing its own --out (e.g. a Slurm "
                        "job array); join them with 'simvo merge OUT SHARD...'")
    p.add_argument("--recipe", default=None,
                   help="a dataset recipe YAML (e.g. model/ci/recipe.yaml): its splits replace the flight options")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args) -> int:
    import sys

    from simvo.jobs.generate import (check_jobs, generate, parse_shard, plan_jobs, plan_recipe, planned_rerenders,
                                     write_shard_manifest)
    from simvo.io.output_policy import check_dataset_root

    climates = [*args.climates, *(args.seasons or ())]
    shard = parse_shard(args.shard)
    if args.recipe:
        all_jobs = plan_recipe(args.recipe, args.out)
    else:
        all_jobs = plan_jobs(scene=args.scene, flights=args.flights, climates=climates,
                             count=args.count, seed=args.seed, resolution_px=args.resolution, views=list(args.views),
                             out_root=args.out, quality=args.quality)
    jobs = all_jobs[shard[0]::shard[1]]
    from simvo.commands.argtypes import check_threads

    check_threads(args.jobs, "--jobs")
    specs = [f for f in (args.flights or []) if str(f).endswith((".yaml", ".yml"))] + ([args.recipe] if args.recipe else [])
    for root in sorted({j.out_root for j in jobs}):
        check_dataset_root(root, inputs=specs)  # never /, above the working folder, or holding a spec it reads
    if args.shard:
        check_dataset_root(args.out, inputs=specs)
        write_shard_manifest(args.out, shard, all_jobs)
    check_jobs(jobs)
    for job, why in planned_rerenders(jobs):
        print(f"re-rendering {job.climate_dir}/{job.trajectory}: {why}")
    results = generate(jobs, workers=args.jobs, show_progress=not args.quiet)
    failed = [r for r in results if r.status == "failed"]
    for r in results:
        where = f"{r.job.climate_dir}/{r.job.trajectory}"
        if r.status == "written":
            note = f" ({r.message})" if r.message else ""
            print(f"wrote {where}: {r.frames} frames in {r.seconds:.1f} s ({r.frames / max(r.seconds, 1e-9):.1f} fps){note}")
        elif r.status == "skipped":
            print(f"skipped {where}: {r.message}")
        else:
            print(f"simvo: error: {where}: {r.message}", file=sys.stderr)
    return 2 if failed else 0
