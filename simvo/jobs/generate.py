"""Synthetic Mid-Air datasets: fly, render and write flights (the ``simvo generate`` job).

Data flow per trajectory: scene + flight spec -> physics flight at 100 Hz (``simvo.sim``) ->
Mid-Air ground truth, IMU and GPS (``simvo.sensors``) -> off-screen renders at 25 Hz ->
``<out>/<Scene>/<climate>/`` through the Mid-Air writer (``simvo.io.midair``).

A *climate* is a Mid-Air condition (sunny, sunset, foggy, cloudy) or a season (spring, fall,
winter, rendered in sunny light). The thousands digit of the trajectory number encodes it as in
Mid-Air; the same physical flight is rendered once per climate.

Robustness: every trajectory's images go to hidden temporary folders that are renamed when the
trajectory is whole, and its HDF5 group is added last (atomically, see
:func:`simvo.io.midair.write_trajectory`; the one commit path
:func:`simvo.io.midair.commit_trajectory`, shared with the env's recordings). Re-running skips
trajectories whose group exists and whose image files are all there (count and bytes:
:func:`incomplete_files`) and re-renders the others, so a killed run resumes where it stopped and
leaves nothing half-written. When the jobs have run, each climate's ``sensor_records.hdf5`` is
made self-contained (:func:`simvo.io.midair.finish_climate`). ``--shard i/N`` runs a share of the
job list and records it (:func:`write_shard_manifest`) for ``simvo merge``.

A dataset is what was asked or an error: a flight spec's ``scene:`` must be the scene flown
(:func:`resolve_scene`); a flight whose planned path leaves the scene's flyable box fails before
rendering; a climate folder records the settings it was written with (:func:`dataset_settings`,
:func:`trajectory_settings`) and a run with other settings, or another flight under an existing
trajectory number, is refused (:func:`check_existing`) instead of being mixed in or skipped.

Images: depth PNGs hold Euclidean range in metres (converted from the renderer's planar z-depth
per pixel in float64, then float16), stereo disparity is ``512 px x B / z`` at Mid-Air's 1024 px
scale whatever the resolution (:mod:`simvo.io.midair`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from simvo import __version__
from simvo.errors import ConfigError, FormatError, SimulationError, SimvoError
from simvo.io import midair
from simvo.io.midair import CLIMATE_DIGIT
from simvo.io.midair import merge as _merge
from simvo.io.staging import ImageFolders
from simvo.rates import MIDAIR_CAMERA_RATE_HZ, MIDAIR_GT_RATE_HZ
from simvo.sensors.records import build_trajectory_record, sensors_for_flight
from simvo.sim.cameras import FOV_DEG, camera_local_positions

#: Mid-Air's seasons (its "PLE" environment); the conditions are the other climates of CLIMATE_DIGIT.
SEASONS = ("spring", "fall", "winter")
#: Views written by default; ``all`` adds the stereo pair products, normals and the down camera.
DEFAULT_VIEWS = ("color_left", "depth", "segmentation")
ALL_VIEWS = ("color_left", "color_right", "color_down", "depth", "segmentation", "normals",
             "stereo_disparity", "stereo_occlusion")
CAMERA_RATE_HZ = MIDAIR_CAMERA_RATE_HZ
GT_RATE_HZ = MIDAIR_GT_RATE_HZ
DEFAULT_SCENE = "ci_small"
#: The flight flown when no --flight is given, per scene.
DEFAULT_FLIGHTS: dict[str, str] = {"ci_small": "ci_small_short", "outdoor": "outdoor_survey", "urban": "urban_canyon"}
#: How the depth and disparity files are defined (recorded with every dataset, see dataset_settings).
DEPTH_DEFINITION = midair.DEPTH_DEFINITION
DISPARITY_DEFINITION = midair.DISPARITY_DEFINITION

def resolve_scene(scene: str | None, flights: Sequence[str]) -> str:
    """The scene to fly ``flights`` in: ``scene``, or the one their specs name when ``scene`` is None.

    Raises:
        ConfigError: a spec written for another scene than ``scene``, specs naming different
            scenes with no ``scene`` given, or an unknown scene.
    """
    from simvo.sim.flight_spec import load_flight_spec
    from simvo.sim.scene import SCENE_NAMES

    named = {}
    for flight in dict.fromkeys(flights):
        spec_scene = load_flight_spec(flight).scene
        if spec_scene is not None:
            named[flight] = spec_scene
    if scene is None:
        scenes = sorted(set(named.values()))
        if len(scenes) > 1:
            raise ConfigError(f"the flights are written for different scenes ({', '.join(scenes)}); "
                              "generate each scene in its own run")
        scene = scenes[0] if scenes else DEFAULT_SCENE
    if scene not in SCENE_NAMES:
        raise ConfigError(f"unknown scene {scene!r}; choose from {', '.join(SCENE_NAMES)}")
    for flight, spec_scene in named.items():
        if spec_scene != scene:
            raise ConfigError(f"flight {flight!r} is written for scene {spec_scene!r}, not {scene!r}: give "
                              f"--scene {spec_scene} or a flight for {scene} (e.g. {DEFAULT_FLIGHTS.get(scene, '')})")
    return scene


def climate_condition_season(climate: str) -> tuple[str, str]:
    """Map a climate name to the scene builder's (condition, season)."""
    if climate not in CLIMATE_DIGIT:
        raise ConfigError(f"unknown climate {climate!r}; choose from {', '.join(CLIMATE_DIGIT)}")
    return ("sunny", climate) if climate in SEASONS else (climate, "summer")


def parse_views(views: Sequence[str] | str) -> tuple[str, ...]:
    """Validate a view list (``"all"`` expands to every Mid-Air view we render)."""
    if isinstance(views, str):
        views = [v for v in views.split(",") if v]
    if list(views) == ["all"]:
        return ALL_VIEWS
    bad = [v for v in views if v not in ALL_VIEWS]
    if bad:
        raise ConfigError(f"unknown view(s) {bad}; choose from {', '.join(ALL_VIEWS)} or 'all'")
    if "color_left" not in views:
        raise ConfigError("the views must include color_left (the VO camera)")
    return tuple(dict.fromkeys(views))


def parse_shard(text: str | None) -> tuple[int, int]:
    """``"i/N"`` (1-based i) -> (i-1, N)."""
    if not text:
        return 0, 1
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ConfigError(f"--shard must look like 2/8, got {text!r}") from None
    if not 1 <= i <= n:
        raise ConfigError(f"--shard {text}: need 1 <= i <= N")
    return i - 1, n


@dataclass(frozen=True)
class Job:
    """One trajectory to write: a flight (spec + index) rendered under one climate."""

    scene: str
    flight: str  # spec name or path
    flight_index: int
    climate: str
    seed: int
    resolution_px: int
    views: tuple[str, ...]
    out_root: str
    quality: str = "full"  # render quality preset (simvo.sim.scene.QUALITIES)

    @property
    def number(self) -> int:
        return CLIMATE_DIGIT[self.climate] * 1000 + self.flight_index

    @property
    def trajectory(self) -> str:
        return f"trajectory_{self.number:04d}"

    @property
    def climate_dir(self) -> Path:
        return Path(self.out_root) / self.scene / self.climate


@dataclass
class JobResult:
    job: Job
    status: str  # "written" | "skipped" | "failed"
    frames: int = 0
    seconds: float = 0.0
    message: str = ""


def plan_jobs(*, scene: str | None, flights: Sequence[str] | None, climates: Sequence[str], count: int, seed: int,
              resolution_px: int, views: Sequence[str], out_root, shard: tuple[int, int] = (0, 1),
              seeds: Sequence[int] | None = None, quality: str = "full") -> list[Job]:
    """The deterministic job list (flights x count x climates), then this shard's share of it.

    Flight i (numbered across specs and counts) flies with seed ``seed + i``, or ``seeds[i]``
    when an explicit list is given (recipes); its climates share that seed. ``scene`` None: the
    scene the flight specs name (:func:`resolve_scene`); ``flights`` None: the scene's
    :data:`DEFAULT_FLIGHTS` entry.
    """
    if flights is None:
        scene = scene or DEFAULT_SCENE
        if scene not in DEFAULT_FLIGHTS:
            raise ConfigError(f"no default flight for scene {scene!r}; give --flight")
        flights = [DEFAULT_FLIGHTS[scene]]
    scene = resolve_scene(scene, flights)
    if count < 1:
        raise ConfigError("--count must be at least 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"--seed must be a whole number >= 0, got {seed!r}")
    from simvo.io.output_policy import safe_name
    from simvo.sim.scene import SCENE_NAMES

    if safe_name(scene, "scene") not in SCENE_NAMES:
        raise ConfigError(f"unknown scene {scene!r}; choose from {', '.join(SCENE_NAMES)}")
    if not flights:
        raise ConfigError("no flights to fly")
    if count * len(flights) > 1000:
        raise ConfigError("at most 1000 flights per climate (Mid-Air numbers them 000-999)")
    if not 16 <= resolution_px <= 4096:
        raise ConfigError(f"resolution {resolution_px} px is outside 16..4096")
    for c in climates:
        climate_condition_season(c)
    from simvo.sim.scene import QUALITIES

    if quality not in QUALITIES:
        raise ConfigError(f"unknown quality {quality!r}; choose from {', '.join(QUALITIES)}")
    views = parse_views(views)
    jobs = []
    if seeds is not None and len(seeds) != count * len(flights):
        raise ConfigError(f"{len(seeds)} seeds given for {count * len(flights)} flights")
    index = 0
    for flight in flights:
        for k in range(count):
            flight_seed = int(seeds[index]) if seeds is not None else seed + index
            for climate in climates:
                jobs.append(Job(scene, flight, index, climate, flight_seed, resolution_px, views, str(out_root),
                                quality))
            index += 1
    i, n = shard
    return jobs[i::n]


def plan_recipe(path, out_root, shard: tuple[int, int] = (0, 1)) -> list[Job]:
    """Jobs of a dataset recipe (YAML: scene, resolution_px, views, splits of flights/seeds/climates).

    Each split is written under ``<out_root>/<split>/``; see ``model/ci/recipe.yaml``.
    """
    from simvo.config import read_yaml

    path = Path(path)
    data = read_yaml(path, "recipe")
    if not isinstance(data, dict) or not isinstance(data.get("splits"), dict) or not data["splits"]:
        raise ConfigError(f"{path}: a recipe needs a 'splits' mapping")
    unknown = set(data) - {"name", "scene", "resolution_px", "views", "quality", "splits", "description"}
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {sorted(unknown)}")
    from simvo.io.output_policy import safe_name

    jobs: list[Job] = []
    for split, spec in data["splits"].items():
        safe_name(split, f"{path}: split name")  # it becomes <out_root>/<split>/
        if not isinstance(spec, dict) or not {"flights", "seeds", "climates"} <= set(spec):
            raise ConfigError(f"{path}: split {split!r} needs flights, seeds and climates")
        for key in ("flights", "seeds", "climates"):
            if not isinstance(spec[key], list) or not spec[key]:
                raise ConfigError(f"{path}: split {split!r}: {key} must be a non-empty list, got {spec[key]!r}")
        flights, seeds = list(spec["flights"]), list(spec["seeds"])
        bad = [f for f in flights if not isinstance(f, str)]
        if bad:
            raise ConfigError(f"{path}: split {split!r}: flights must be names or paths, got {bad[0]!r}")
        bad = [v for v in seeds if isinstance(v, bool) or not isinstance(v, int) or v < 0]
        if bad:
            raise ConfigError(f"{path}: split {split!r}: seeds must be whole numbers >= 0, got {bad[0]!r}")
        bad = [c for c in spec["climates"] if not isinstance(c, str)]
        if bad:
            raise ConfigError(f"{path}: split {split!r}: climates must be names, got {bad[0]!r}")
        if not isinstance(data.get("resolution_px", 128), int) or isinstance(data.get("resolution_px"), bool):
            raise ConfigError(f"{path}: resolution_px must be a whole number of pixels, got {data['resolution_px']!r}")
        if len(seeds) % len(flights):
            raise ConfigError(f"{path}: split {split!r}: the seeds must divide evenly among the flights")
        jobs += plan_jobs(scene=data.get("scene"), flights=flights, climates=list(spec["climates"]),
                          count=len(seeds) // len(flights), seed=0, seeds=seeds,
                          resolution_px=int(data.get("resolution_px", 128)),
                          views=data.get("views", list(DEFAULT_VIEWS)), out_root=Path(out_root) / str(split),
                          quality=str(data.get("quality", "full")))
    i, n = shard
    return jobs[i::n]


# ----------------------------------------------------------------------------- one trajectory


@dataclass
class _Flight:
    record: object  # simvo.sim.physics.FlightRecord
    gt: object  # simvo.sensors.groundtruth.MidAirGroundTruth
    imu: object
    gps: object
    frame_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, int))


def fly(job: Job):
    """Simulate the job's flight and its sensors (deterministic in ``job.seed``); no rendering."""
    from simvo.sim.flight_spec import load_flight_spec
    from simvo.sim.physics import simulate_flight
    from simvo.sim.planner import plan_reference
    from simvo.sim.scene import build_scene

    condition, season = climate_condition_season(job.climate)
    bundle = build_scene(job.scene, condition=condition, season=season, seed=0,
                         render_size=(job.resolution_px, job.resolution_px), quality=job.quality)
    spec = load_flight_spec(job.flight)
    if spec.scene is not None and spec.scene != job.scene:
        raise ConfigError(f"flight {job.flight!r} is written for scene {spec.scene!r}, not {job.scene!r}")
    reference = plan_reference(spec, scene=bundle, seed=job.seed)
    where = f"flight {job.flight!r} (seed {job.seed}) in scene {job.scene!r}"
    t_s = np.append(np.arange(0.0, reference.duration_s, 0.05), reference.duration_s)
    check_in_bounds(np.array([sp.position_xyz for sp in reference.sample_many(t_s)]), t_s, bundle.bounds,
                    f"{where}: the planned path")
    # Mid-Air's rates are fixed: 100 Hz ground truth, 25 Hz camera (physics and control from the spec).
    record = simulate_flight(bundle, reference, physics_rate_hz=spec.rates.physics_hz,
                             control_rate_hz=spec.rates.control_hz, gt_rate_hz=int(GT_RATE_HZ), seed=job.seed)
    check_in_bounds(record.position_xyz, np.arange(len(record.position_xyz)) / GT_RATE_HZ, bundle.bounds,
                    f"{where}: the flown path", SimulationError)
    gt, imu_r, gps_r = sensors_for_flight(record.position_xyz, record.quat_wxyz, job.seed)
    step = int(GT_RATE_HZ / CAMERA_RATE_HZ)
    frames = (len(record.position_xyz) - 1) // step + 1
    return bundle, _Flight(record, gt, imu_r, gps_r, np.arange(frames) * step)


def check_in_bounds(positions_xyz: np.ndarray, times_s: np.ndarray, bounds, what: str,
                    error: type[SimvoError] = ConfigError) -> None:
    """Raise ``error`` at the first of ``positions_xyz`` (N, 3), z-up world m, outside the scene's box."""
    outside = np.flatnonzero(~bounds.contains(positions_xyz))
    if outside.size:
        i = int(outside[0])
        p = positions_xyz[i]
        raise error(
            f"{what} leaves the scene's flyable box at t = {times_s[i]:.2f} s, position ({p[0]:.1f}, {p[1]:.1f}, "
            f"{p[2]:.1f}) m; box {np.round(bounds.min_xyz, 1).tolist()} .. {np.round(bounds.max_xyz, 1).tolist()} m "
            "(z-up world): fly a spec written for this scene")


def _write_frame_views(renderer, bundle, data, view_dirs: dict[str, Path], frame: int, K: np.ndarray,
                       baseline_m: float, writer) -> None:
    """Render one frame's views; encoding and writing go to ``writer`` (an AsyncWriter) threads."""
    from simvo.io import images, midair
    from simvo.sensors import camera

    wanted = set(view_dirs)
    need_left_depth = bool(wanted & {"depth", "normals", "stereo_disparity", "stereo_occlusion"})
    left = renderer.render(data, "color_left", color=True, depth=need_left_depth,
                           segmentation="segmentation" in wanted)
    name = f"{frame:06d}"
    writer.submit(images.write_color_jpeg, view_dirs["color_left"] / f"{name}.JPEG", left.color_rgb)
    if "depth" in wanted:  # Mid-Air depth is range, the renderer's is planar z-depth
        writer.submit(lambda p, z: images.write_depth_png(p, camera.range_from_zdepth(z, K)),
                      view_dirs["depth"] / f"{name}.PNG", left.depth_m)
    if "segmentation" in wanted:
        writer.submit(images.write_label_png, view_dirs["segmentation"] / f"{name}.PNG", bundle.class_image(left.geom_id))
    if "normals" in wanted:
        writer.submit(lambda p, d: images.write_normals_png(p, camera.normals_from_depth(d, K)),
                      view_dirs["normals"] / f"{name}.PNG", left.depth_m)
    if "stereo_disparity" in wanted:
        writer.submit(lambda p, d: images.write_disparity_png(  # at Mid-Air's 1024 px scale, any resolution
            p, camera.disparity_from_depth(d, midair.DISPARITY_FOCAL_PX, baseline_m)),
                      view_dirs["stereo_disparity"] / f"{name}.PNG", left.depth_m)
    if wanted & {"color_right", "stereo_occlusion"}:
        right = renderer.render(data, "color_right", color="color_right" in wanted,
                                depth="stereo_occlusion" in wanted)
        if "color_right" in wanted:
            writer.submit(images.write_color_jpeg, view_dirs["color_right"] / f"{name}.JPEG", right.color_rgb)
        if "stereo_occlusion" in wanted:
            writer.submit(lambda p, dl, dr: images.write_label_png(
                p, camera.stereo_occlusion(dl, dr, K[0, 0], baseline_m)),
                view_dirs["stereo_occlusion"] / f"{name}.PNG", left.depth_m, right.depth_m)
    if "color_down" in wanted:
        down = renderer.render(data, "color_down", color=True, depth=False)
        writer.submit(images.write_color_jpeg, view_dirs["color_down"] / f"{name}.JPEG", down.color_rgb)


def dataset_settings(job: Job) -> dict:
    """What every trajectory of one climate folder shares; recorded in its HDF5 file and sidecar
    (:func:`simvo.io.midair.settings_record`, the same record as the env's recordings)."""
    return midair.settings_record(scene=job.scene, climate=job.climate, resolution_px=job.resolution_px,
                                  views=job.views, quality=job.quality, fov_deg=FOV_DEG,
                                  camera_rate_hz=CAMERA_RATE_HZ, simvo_version=__version__)


#: The keys of trajectory_settings that decide whether a trajectory is the one asked for.
FLIGHT_IDENTITY = ("flight", "flight_spec_sha256", "seed")


def trajectory_settings(job: Job) -> dict:
    """What one trajectory group was flown from (recorded on the group): flight spec, its digest, seed."""
    from simvo.sim.flight_spec import flight_spec_digest, load_flight_spec

    return {"flight": load_flight_spec(job.flight).name, "flight_source": str(job.flight),
            "flight_spec_sha256": flight_spec_digest(job.flight), "seed": job.seed,
            "flight_index": job.flight_index}


def check_existing(job: Job, recorded=None) -> bool:
    """True when ``job``'s trajectory is already in its climate folder as asked (skip it), False when absent.

    ``recorded``: :func:`simvo.io.midair.read_settings` of the folder (read when None).

    Raises:
        FormatError: the folder was written with other settings (:func:`dataset_settings`), or
            holds this trajectory number from another flight, spec or seed.
    """
    from simvo.io import midair

    folder, flights = recorded if recorded is not None else midair.read_settings(job.climate_dir)
    path = job.climate_dir / midair.SENSOR_RECORDS
    midair.check_dataset_settings(path, folder, len(flights), dataset_settings(job))
    if job.trajectory not in flights:
        return False
    have, want = flights[job.trajectory] or {}, trajectory_settings(job)
    diff = midair.settings_differences({k: have.get(k) for k in FLIGHT_IDENTITY}, {k: want[k] for k in FLIGHT_IDENTITY})
    if diff:
        raise FormatError(f"{path}: {job.trajectory} holds another flight ({'; '.join(diff)}); "
                          "write to a new --out folder (or delete this one to re-render)")
    return True


def check_jobs(jobs: Sequence[Job]) -> None:
    """Run :func:`check_existing` over a job list before anything is rendered (one read per folder)."""
    from simvo.io import midair

    cache: dict[Path, tuple] = {}
    for job in jobs:
        if job.climate_dir not in cache:
            cache[job.climate_dir] = midair.read_settings(job.climate_dir)
        check_existing(job, cache[job.climate_dir])


def run_job(job: Job, progress: Callable[[int], None] | None = None) -> JobResult:
    """Fly, render and write one trajectory; skip it when its HDF5 group already holds this flight.

    Raises:
        FormatError: the climate folder holds other settings or another flight under this
            trajectory number (:func:`check_existing`).
    """
    import time

    from simvo import geometry as geo
    from simvo.io import midair
    from simvo.io.async_writer import AsyncWriter
    from simvo.sim.physics import new_data, pose_recorded_state
    from simvo.sim.render import OffscreenRenderer

    t0 = time.perf_counter()
    climate_dir = job.climate_dir
    rerender = None
    if check_existing(job):
        rerender = incomplete_files(job)
        if rerender is None:
            return JobResult(job, "skipped", message="already complete")
    bundle, flight = fly(job)
    model = bundle.model
    data = new_data(model)
    W = job.resolution_px
    K = geo.intrinsics_from_fov(W, W, FOV_DEG)
    local = camera_local_positions(model)
    baseline_m = float(np.linalg.norm(local.get("color_right", np.array([0.0, 1.0, 0.0])) - local["color_left"]))

    folders = ImageFolders(climate_dir, job.trajectory, job.views, replace_listed=rerender is not None)
    with folders as tmp_dirs, OffscreenRenderer(model, W, W) as renderer:
        with AsyncWriter() as writer:
            for frame, row in enumerate(flight.frame_rows):
                pose_recorded_state(model, data, flight.record.qpos[row])
                _write_frame_views(renderer, bundle, data, tmp_dirs, frame, K, baseline_m, writer)
                if progress is not None:
                    progress(1)
        n_frames = len(flight.frame_rows)
        rec = build_trajectory_record(flight.gt, flight.imu, flight.gps, name=job.trajectory, views=job.views,
                                      n_frames=n_frames, local_positions=local)
        # Image folders, HDF5 group and sidecar are committed together under the lock that guards the
        # HDF5 file: a second run into the same folder waits here, then finds the group and stops.
        with midair.climate_lock(climate_dir):
            # another run may have written meanwhile: the same flight is skipped, anything else refused
            if check_existing(job) and (rerender is None or incomplete_files(job) is None):
                folders.done()
                return JobResult(job, "skipped", message="written meanwhile by another run")
            settings = dataset_settings(job)
            midair.commit_trajectory(
                climate_dir, job.trajectory, rec, folders, dataset_settings=settings,
                trajectory_settings=trajectory_settings(job), overwrite=rerender is not None,
                sidecar=midair.scene_sidecar(settings, class_names=bundle.class_names, stereo_baseline_m=baseline_m,
                                             generator="simvo generate"))
    message = f"re-rendered: {rerender}" if rerender is not None else ""
    return JobResult(job, "written", n_frames, time.perf_counter() - t0, message)


def planned_rerenders(jobs: Sequence[Job]) -> list[tuple[Job, str]]:
    """The jobs whose trajectory is listed but whose image files are not whole, with why (what a run
    re-renders; :func:`incomplete_files`). Call after :func:`check_jobs`."""
    out = []
    cache: dict[Path, tuple] = {}
    for job in jobs:
        if job.climate_dir not in cache:
            cache[job.climate_dir] = midair.read_settings(job.climate_dir)
        if check_existing(job, cache[job.climate_dir]):
            why = incomplete_files(job)
            if why is not None:
                out.append((job, why))
    return out


def incomplete_files(job: Job) -> str | None:
    """Why ``job``'s listed trajectory must be re-rendered (its image files are not all there:
    count, empty files, the bytes recorded at commit), or None when it is whole."""
    _, flights = midair.read_settings(job.climate_dir)
    return midair.image_files_problem(job.climate_dir, job.trajectory, job.views, flights.get(job.trajectory))


def _run_job_safely(job: Job, progress: Callable[[int], None] | None = None) -> JobResult:
    """:func:`run_job` with bad input and unwritable outputs (full disk, read-only, ``/proc``, a file
    where a folder belongs) reported in the result, one line, instead of raised."""
    from simvo.io.output_policy import os_errors

    try:
        with os_errors(f"--out {job.out_root}"):
            return run_job(job, progress=progress)
    except SimvoError as exc:
        return JobResult(job, "failed", message=str(exc))


def generate(jobs: Iterable[Job], workers: int = 1, show_progress: bool = True) -> list[JobResult]:
    """Run jobs, in ``workers`` processes when more than one; failures are collected, not raised.

    When the jobs have run, each climate folder they write is made self-contained
    (:func:`simvo.io.midair.finish_climate`: its ``sensor_records.hdf5`` holds every trajectory
    inline, as Mid-Air's does), also when some jobs failed (what was written is whole).

    Raises:
        FormatError: before anything is rendered, when a job's climate folder was written with
            other settings or holds another flight under its trajectory number (:func:`check_jobs`).
    """
    from tqdm import tqdm

    jobs = list(jobs)
    check_jobs(jobs)
    results: list[JobResult] = []
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            desc = f"{job.scene}/{job.climate}/{job.trajectory}"
            with tqdm(desc=desc, unit="frame", disable=not show_progress, leave=True) as bar:
                results.append(_run_job_safely(job, progress=bar.update))
    else:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")  # a fresh GL context per process
        with ctx.Pool(processes=workers) as pool, tqdm(total=len(jobs), unit="traj", disable=not show_progress) as bar:
            for res in pool.imap_unordered(_run_job_safely, jobs):
                results.append(res)
                bar.update(1)
    finish_folders(jobs)
    return results


def finish_folders(jobs: Sequence[Job]) -> list[Path]:
    """Make every climate folder of ``jobs`` that exists self-contained (the run is complete);
    returns those rewritten."""
    from simvo.io.output_policy import os_errors

    done = []
    for climate_dir in sorted({j.climate_dir for j in jobs}):
        if (climate_dir / midair.SENSOR_RECORDS).is_file():
            with os_errors(f"--out {climate_dir}"):
                if midair.finish_climate(climate_dir):
                    done.append(climate_dir)
    return done


#: Written into each shard's --out by ``generate --shard i/N`` (read by ``simvo merge``).
SHARD_MANIFEST = _merge.SHARD_MANIFEST


def _job_rows(jobs: Sequence[Job], out_root) -> list[list]:
    """What identifies each job whatever --out is: climate folder relative to ``out_root``, trajectory,
    the flight spec's digest (not its path, which differs between hosts), seed and image settings."""
    from simvo.sim.flight_spec import flight_spec_digest

    digests: dict[str, str] = {}
    rows = []
    for j in jobs:
        if j.flight not in digests:
            digests[j.flight] = flight_spec_digest(j.flight)
        rel = Path(j.climate_dir).resolve().relative_to(Path(out_root).resolve()).as_posix()
        rows.append([rel, j.trajectory, digests[j.flight], j.seed, j.resolution_px, list(j.views), j.quality])
    return rows


def write_shard_manifest(out_root, shard: tuple[int, int], all_jobs: Sequence[Job]) -> Path:
    """Write ``<out_root>/simvo_shard.json`` for ``generate --shard i/N`` (what ``simvo merge`` checks).

    It holds the shard ``[i, N]`` (1-based i), the SHA-256 of the whole plan (every shard's jobs,
    independent of --out: the shards of one job agree on it) and this shard's trajectories
    (climate folder relative to ``out_root``, name). Refuses a folder holding another plan's manifest.
    """
    import hashlib
    import json

    from simvo.io.atomic import atomic_write_text

    i, n = shard
    rows = _job_rows(all_jobs, out_root)
    doc = {"format": "simvo-shard", "version": 1, "shard": [i + 1, n],
           "plan_sha256": hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest(),
           "trajectories": [[r[0], r[1]] for r in rows[i::n]]}
    path = Path(out_root) / SHARD_MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = None
        if not isinstance(old, dict) or old.get("format") != "simvo-shard":
            raise ConfigError(f"{path} exists and is not simvo's shard manifest; refusing to replace it")
        if (old.get("shard"), old.get("plan_sha256")) != (doc["shard"], doc["plan_sha256"]):
            raise ConfigError(f"{out_root} holds shard {old.get('shard')} of another plan or shard; "
                              f"give each shard its own --out")
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")
    return path
