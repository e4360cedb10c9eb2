"""Fly a mission closed-loop on the navigation estimate (the ``simvo fly`` job).

The built-in policy is a waypoint follower on the *estimated* state only: it turns towards
the current waypoint (relative position from the observation's ``goal``), flies at the
mission's cruise speed, slows down within ``slow_radius_m`` and climbs or descends to the
waypoint's height. Success, errors and distances are judged on the true state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np


@dataclass
class FlightReport:
    """Outcome of one closed-loop mission.

    Attributes:
        success: the drone arrived by its estimate and the true position is within the goal radius.
        reason: the env's outcome: "goal", "missed" (arrived by the estimate, not truly), "crash",
            "geofence", "nav fault" (the flight stack stopped trusting its source and held) or "time limit".
        final_true_error_m: true distance from the goal at the end.
        final_nav_error_m: distance between the estimated and the true position at the end.
        distance_flown_m: true path length.
        nav_error_per_distance: final_nav_error_m / distance_flown_m (VO drift per metre).
        time_s: simulated time. steps: env steps. return_: summed reward.
        true_xyz, est_xyz: (T, 3) positions per env step (z-up world).
        graded: the env's graded figures (:meth:`simvo.envs.vonav_v0.VONavEnv.graded`): time to the
            first 1 m / 3 m nav error, fraction of the path within 1 m / 3 m of the plan, mean NEES.
        nav_fault: the stack's fault reason, or None.
        fault: the injected fault's label, or None.
        depth_flight: with ``collect_depth``, the flight's range depth frames and camera poses in memory
            (:meth:`simvo.envs.vonav_v0.VONavEnv.depth_flight`); else None.
    """

    mission: str
    nav_source: str
    success: bool
    reason: str
    final_true_error_m: float
    final_nav_error_m: float
    distance_flown_m: float
    nav_error_per_distance: float
    time_s: float
    steps: int
    return_: float
    true_xyz: np.ndarray = field(repr=False)
    est_xyz: np.ndarray = field(repr=False)
    waypoints_xyz: np.ndarray = field(repr=False)
    recorded: str | None = None
    graded: dict = field(default_factory=dict)
    nav_fault: str | None = None
    fault: str | None = None
    depth_flight: object | None = field(default=None, repr=False)

    def summary(self) -> dict:
        keys = ("mission", "nav_source", "success", "reason", "final_true_error_m", "final_nav_error_m",
                "distance_flown_m", "nav_error_per_distance", "time_s", "steps", "return_", "recorded",
                "nav_fault", "fault")
        return {**{k: getattr(self, k) for k in keys}, **self.graded}


def waypoint_policy(obs: dict, *, cruise_speed_mps: float, max_speed_mps: float, max_climb_mps: float,
                    max_yaw_rate_rad_s: float, slow_radius_m: float = 3.0, yaw_gain: float = 1.5) -> np.ndarray:
    """Normalised velocity action towards ``obs["goal"]`` (heading frame: forward, left, up)."""
    g = np.asarray(obs["goal"], float)
    horiz = np.hypot(g[0], g[1])
    speed = cruise_speed_mps * min(1.0, np.linalg.norm(g) / slow_radius_m)
    bearing = np.arctan2(g[1], g[0])
    # fly forward when roughly facing the waypoint, otherwise turn first
    forward = speed * max(0.0, np.cos(bearing)) if horiz > 1e-6 else 0.0
    lateral = speed * np.sin(bearing) * 0.3 if horiz > 1e-6 else 0.0
    climb = np.clip(g[2], -max_climb_mps, max_climb_mps)
    yaw_rate = np.clip(yaw_gain * bearing, -max_yaw_rate_rad_s, max_yaw_rate_rad_s) if horiz > 0.5 else 0.0
    return np.array([forward / max_speed_mps, lateral / max_speed_mps, climb / max_climb_mps,
                     yaw_rate / max_yaw_rate_rad_s], dtype=np.float32)


def fly_mission(mission: str = "ci_small_hop", *, nav_source: str = "vo", checkpoint: str | None = None,
                seed: int = 0, record_dir: str | None = None, rerun_path: str | None = None,
                show_progress: bool = False, collect_depth: bool = False, **env_kwargs) -> FlightReport:
    """Fly one episode of ``simvo/VONav-v0`` with the waypoint policy; returns the report.

    With ``collect_depth`` the report also holds the flight's range depth and camera poses in memory
    (``report.depth_flight``, :meth:`simvo.envs.vonav_v0.VONavEnv.depth_flight`; no colour frames kept).
    """
    from tqdm import tqdm

    from simvo.envs.vonav_v0 import VONavEnv

    env = VONavEnv(mission=mission, nav_source=nav_source, checkpoint=checkpoint, record_dir=record_dir,
                   collect_depth=collect_depth, render_mode="rgb_array", **env_kwargs)
    try:
        obs, info = env.reset(seed=seed)
        lim = env.limits
        true_xyz, est_xyz, frames = [info["true_position"]], [info["est_position"]], [env.render()]
        total = 0.0
        max_steps = int(np.ceil(env.mission.time_limit_s / env.dt)) + 1
        with tqdm(total=max_steps, desc=f"fly {env.mission.name} ({nav_source})", disable=not show_progress) as bar:
            while True:
                a = waypoint_policy(obs, cruise_speed_mps=env.mission.cruise_speed_mps, max_speed_mps=lim[0],
                                    max_climb_mps=lim[2], max_yaw_rate_rad_s=lim[3])
                obs, r, term, trunc, info = env.step(a)
                total += r
                true_xyz.append(info["true_position"])
                est_xyz.append(info["est_position"])
                if rerun_path:
                    frames.append(env.render())
                bar.update(1)
                if term or trunc:
                    reason = info["outcome"]
                    break
        flown = info["distance_flown_m"]
        report = FlightReport(
            mission=env.mission.name, nav_source=nav_source, success=bool(info["is_success"]), reason=reason,
            final_true_error_m=float(info["distance_to_goal_m"]), final_nav_error_m=float(info["nav_error_m"]),
            distance_flown_m=float(flown), nav_error_per_distance=float(info["nav_error_m"] / max(flown, 1e-9)),
            time_s=float(info["time_s"]), steps=len(true_xyz) - 1, return_=float(total),
            true_xyz=np.array(true_xyz), est_xyz=np.array(est_xyz), waypoints_xyz=env.mission.waypoints_xyz.copy(),
            recorded=info.get("recorded"), graded=env.graded(), nav_fault=info.get("nav_fault"),
            fault=None if env.fault is None else env.fault.label,
            depth_flight=env.depth_flight() if collect_depth else None,
        )
        if rerun_path:
            _log_rerun(report, frames, rerun_path)
        return report
    finally:
        env.close()


def plot_flight(report: FlightReport, path) -> Path:
    """Top and side views of the true and estimated paths with the waypoints; PNG (atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from simvo.io.atomic import atomic_path

    t, e, w = report.true_xyz, report.est_xyz, report.waypoints_xyz
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, (i, j), labels in ((ax1, (0, 1), ("x north (m)", "y west (m)")), (ax2, (0, 2), ("x north (m)", "z up (m)"))):
        ax.plot(t[:, i], t[:, j], "k--", label="true")
        ax.plot(e[:, i], e[:, j], "-", color="tab:red", label=f"estimated ({report.nav_source})")
        ax.plot(w[:, i], w[:, j], "o", color="tab:green", label="waypoints")
        ax.plot(t[0, i], t[0, j], "ks", label="start")
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.grid(alpha=0.3)
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.legend(loc="best", fontsize=8)
    status = "reached the goal" if report.success else f"failed ({report.reason})"
    fig.suptitle(f"{report.mission}: {status}; final error {report.final_true_error_m:.2f} m, "
                 f"nav error {report.final_nav_error_m:.2f} m over {report.distance_flown_m:.1f} m")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def _log_rerun(report: FlightReport, frames: list, path) -> None:
    import rerun as rr

    from simvo.io.atomic import atomic_path

    with atomic_path(Path(path)) as tmp:
        rec = rr.RecordingStream("simvo_fly")
        rec.save(str(tmp))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/waypoints", rr.Points3D(report.waypoints_xyz, radii=0.3, colors=[[40, 200, 80]]), static=True)
        for i, (pt, pe) in enumerate(zip(report.true_xyz, report.est_xyz)):
            rec.set_time("step", sequence=i)
            rec.log("world/true_path", rr.LineStrips3D([report.true_xyz[: i + 1]], colors=[[30, 30, 30]]))
            rec.log("world/estimated_path", rr.LineStrips3D([report.est_xyz[: i + 1]], colors=[[220, 40, 40]]))
            if i < len(frames) and frames[i] is not None:
                rec.log("camera/image", rr.Image(frames[i]))
        rec.flush()


# ----------------------------------------------------------------------------- mission suite


def suite_missions(names: Sequence[str] | None = None) -> list[str]:
    """The suite's missions: ``names`` as given, or every mission in ``flights/missions/``, sorted."""
    from simvo.sim.flight_spec import FLIGHTS_DIR

    if names:
        return list(names)
    return sorted(p.stem for p in (FLIGHTS_DIR / "missions").glob("*.yaml"))


@dataclass
class SuiteRow:
    """One mission of a suite run, over its jittered starts.

    Attributes:
        mission: name. runs: flights flown. successes: of them, how many reached the goal (true).
        outcomes: outcome -> count. final_true_error_m: mean true distance to the goal at the end.
        nav_drift_frac: mean of final nav error / distance flown. distance_flown_m: mean true path.
        flow_median_px, flow_translation_median_px: with ``measure_flow``, the mission's optical flow
            per frame pair (:func:`mission_flow`): median over pairs of the per-pair median flow and
            of its translational part, pixels at the onboard camera's width; else None.
        graded: means over the flights of the graded figures (:meth:`FlightReport.graded`); a time to
            the first 1 m / 3 m nav error that never came counts as the flight's duration.
    """

    mission: str
    runs: int
    successes: int
    outcomes: dict
    final_true_error_m: float
    nav_drift_frac: float
    distance_flown_m: float
    flow_median_px: float | None = None
    flow_translation_median_px: float | None = None
    graded: dict = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return self.successes / max(self.runs, 1)


def mission_flow(mission: str, *, resolution_px: int = 128, input_width_px: int | None = None) -> dict:
    """The optical flow a VO network must read on ``mission``, measured in memory (nothing is written).

    The mission is flown on ground truth (seed 0, no start jitter) keeping each frame's range depth
    and camera pose (``fly_mission(collect_depth=True)``); each consecutive frame pair gets its exact
    flow (:func:`simvo.data.flow_stats.pair_flow_figures`, the code behind ``simvo stats --flow``), in
    pixels at ``input_width_px`` (default: the camera's ``resolution_px``). The depth is taken at the
    precision a recording stores it (float16: :func:`simvo.io.images.depth_as_stored`), so the figures
    are those ``simvo stats --flow`` gives on the flight recorded with ``--record-depth``.

    Returns:
        ``{"num_pairs", "input_width_px", "median_px", "translation_median_px", "rotation_median_px"}``:
        medians over pairs of the per-pair figures (None without pairs).
    """
    from simvo.data.flow_stats import FIGURES, distribution, pair_flow_figures
    from simvo.io.images import depth_as_stored

    width = int(input_width_px or resolution_px)
    flight = fly_mission(mission, nav_source="groundtruth", seed=0, resolution_px=resolution_px,
                         collect_depth=True).depth_flight
    figures = pair_flow_figures((depth_as_stored(d) for d in flight.range_m), flight.T_cam0_cam, flight.K)
    return {"num_pairs": int(len(figures["median_px"])), "input_width_px": width,
            **{k: distribution(figures[k] * width)["p50"] for k in FIGURES}}


def fly_suite(missions: Sequence[str] | None = None, *, seeds: Sequence[int] = (0, 1, 2), start_jitter_m: float = 0.5,
              nav_source: str = "vo", checkpoint: str | None = None, show_progress: bool = False,
              measure_flow: bool = False, **env_kwargs) -> tuple[list[SuiteRow], list[FlightReport]]:
    """Fly every mission from every seeded jittered start; rows per mission and every report.

    The seed draws the true take-off point (``start_jitter_m`` uniform per axis, unknown to the
    drone) and every sensor's noise, so one (mission, seed) is one reproducible flight. With
    ``measure_flow`` each row also gets the mission's optical flow (:func:`mission_flow`, one more
    ground-truth flight per mission), so a mission whose motion is sub-pixel says so.
    """
    from tqdm import tqdm

    names = suite_missions(missions)
    reports: list[FlightReport] = []
    rows: list[SuiteRow] = []
    with tqdm(total=len(names) * len(seeds), desc=f"suite ({nav_source})", disable=not show_progress) as bar:
        for name in names:
            mine = []
            for seed in seeds:
                mine.append(fly_mission(name, nav_source=nav_source, checkpoint=checkpoint, seed=int(seed),
                                        start_jitter_m=start_jitter_m, **env_kwargs))
                bar.update(1)
            outcomes: dict[str, int] = {}
            for r in mine:
                outcomes[r.reason] = outcomes.get(r.reason, 0) + 1
            flow = (mission_flow(name, resolution_px=int(env_kwargs.get("resolution_px", 128))) if measure_flow
                    else {"median_px": None, "translation_median_px": None})
            rows.append(SuiteRow(mission=mine[0].mission, runs=len(mine), successes=sum(r.success for r in mine),
                                 graded=graded_means(mine),
                                 outcomes=outcomes,
                                 final_true_error_m=float(np.mean([r.final_true_error_m for r in mine])),
                                 nav_drift_frac=float(np.mean([r.nav_error_per_distance for r in mine])),
                                 distance_flown_m=float(np.mean([r.distance_flown_m for r in mine])),
                                 flow_median_px=flow["median_px"],
                                 flow_translation_median_px=flow["translation_median_px"]))
            reports += mine
    return rows, reports


GRADED_KEYS = ("path_within_1m_frac", "path_within_3m_frac", "time_to_1m_nav_error_s", "time_to_3m_nav_error_s",
               "mean_nees")


def graded_means(reports: Sequence[FlightReport]) -> dict:
    """Means of the graded figures over flights (a time to an error never reached: the flight's time)."""
    out = {}
    for k in GRADED_KEYS:
        vals = []
        for r in reports:
            v = r.graded.get(k)
            if v is None and k.startswith("time_to"):
                v = r.time_s
            if v is not None:
                vals.append(float(v))
        out[k] = float(np.mean(vals)) if vals else None
    return out


def _fmt(v, spec: str) -> str:
    return "-" if v is None or not np.isfinite(v) else format(v, spec)


def _px(v: float | None) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.2f}"


def suite_table_md(rows: Sequence[SuiteRow], *, nav_source: str, seeds: Sequence[int], start_jitter_m: float) -> str:
    """The suite's success table as Markdown (one row per mission and a total)."""
    flow = any(r.flow_median_px is not None for r in rows)
    lines = [f"Mission suite on `{nav_source}`: seeds {', '.join(str(s) for s in seeds)}, start jitter "
             f"+-{start_jitter_m:g} m per axis (unknown to the drone). Success and errors are judged on the true state."
             + (" Flow: the mission's median optical flow per frame pair (all / translational part) at the camera's "
                "width, measured on its ground-truth flight." if flow else ""),
             " Graded: % of the distance flown within 1 m / 3 m of the planned path, seconds to the first 1 m / 3 m "
             "navigation error (the flight's time when never), mean NEES per axis (1 when the filter's covariance is "
             "honest).",
             "", "| mission | success | outcomes | final true error (m) | nav drift (% of distance) | flown (m) | "
             "within 1 / 3 m of plan (%) | to 1 / 3 m nav error (s) | NEES |"
             + (" flow (px) | translation flow (px) |" if flow else ""),
             "|---|---|---|---|---|---|---|---|---|" + ("---|---|" if flow else "")]

    def graded_cells(g: dict) -> str:
        return (f" {_fmt(100 * g['path_within_1m_frac'] if g.get('path_within_1m_frac') is not None else None, '.0f')} / "
                f"{_fmt(100 * g['path_within_3m_frac'] if g.get('path_within_3m_frac') is not None else None, '.0f')} | "
                f"{_fmt(g.get('time_to_1m_nav_error_s'), '.1f')} / {_fmt(g.get('time_to_3m_nav_error_s'), '.1f')} | "
                f"{_fmt(g.get('mean_nees'), '.2f')} |")

    for r in rows:
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(r.outcomes.items()))
        cells = (f" {_px(r.flow_median_px)} | {_px(r.flow_translation_median_px)} |" if flow else "")
        lines.append(f"| {r.mission} | {r.successes}/{r.runs} | {outcomes} | {r.final_true_error_m:.2f} | "
                     f"{100 * r.nav_drift_frac:.1f} | {r.distance_flown_m:.1f} |" + graded_cells(r.graded) + cells)
    runs, wins = sum(r.runs for r in rows), sum(r.successes for r in rows)
    lines.append(f"| **all** | **{wins}/{runs} ({100 * wins / max(runs, 1):.0f}%)** | | "
                 f"{np.mean([r.final_true_error_m for r in rows]):.2f} | "
                 f"{100 * np.mean([r.nav_drift_frac for r in rows]):.1f} | |" + graded_cells(suite_graded(rows))
                 + (" | |" if flow else ""))
    return "\n".join(lines) + "\n"


def suite_graded(rows: Sequence[SuiteRow]) -> dict:
    """The graded figures over a whole suite (means of the missions' means, weighted by runs)."""
    out = {}
    for k in GRADED_KEYS:
        pairs = [(r.graded.get(k), r.runs) for r in rows if r.graded.get(k) is not None]
        out[k] = float(np.average([v for v, _ in pairs], weights=[w for _, w in pairs])) if pairs else None
    return out


def suite_document(rows: Sequence[SuiteRow], reports: Sequence[FlightReport], *, nav_source: str,
                   checkpoint: str | None, seeds: Sequence[int], start_jitter_m: float, resolution_px: int) -> dict:
    """What ``suite.json`` holds: the settings, one entry per mission (with its success rate) and
    one per flight (its report and seed). ``reports`` are in :func:`fly_suite`'s order."""
    from dataclasses import asdict

    return {"nav_source": nav_source, "checkpoint": checkpoint, "seeds": [int(s) for s in seeds],
            "start_jitter_m": start_jitter_m, "resolution_px": resolution_px, "graded": suite_graded(rows),
            "fault": reports[0].fault if reports else None,
            "missions": [{**asdict(r), "success_rate": r.success_rate} for r in rows],
            "flights": [{**r.summary(), "seed": int(seed)} for r, seed in
                        zip(reports, [s for _ in rows for s in seeds])]}


def write_suite(out, rows: Sequence[SuiteRow], reports: Sequence[FlightReport], *, nav_source: str,
                checkpoint: str | None, seeds: Sequence[int], start_jitter_m: float,
                resolution_px: int) -> tuple[str, dict]:
    """Write ``out/suite.json`` (:func:`suite_document`) and ``out/suite.md`` (:func:`suite_table_md`),
    each atomically; returns (the Markdown table, the document)."""
    import json

    from simvo.io.atomic import atomic_write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = suite_document(rows, reports, nav_source=nav_source, checkpoint=checkpoint, seeds=seeds,
                         start_jitter_m=start_jitter_m, resolution_px=resolution_px)
    table = suite_table_md(rows, nav_source=nav_source, seeds=seeds, start_jitter_m=start_jitter_m)
    atomic_write_text(out / "suite.json", json.dumps(doc, indent=2) + "\n")
    atomic_write_text(out / "suite.md", table)
    return table, doc


# ----------------------------------------------------------------------------- fault table


def fault_table_md(results: Sequence[tuple[str, Sequence[SuiteRow]]], *, nav_source: str) -> str:
    """Success under each injected fault (``results``: (fault label or "none", suite rows)) as Markdown:
    how many flights succeeded, how many the stack caught (``nav fault``: it held on the IMU), the
    other outcomes, and the graded figures."""
    lines = [f"Faults injected into `{nav_source}` (simvo/flight/faults.py). Caught: the flight stack declared a "
             "navigation fault and held (a safe end).", "",
             "| fault | success | caught (nav fault) | crash / geofence | final true error (m) | within 3 m of plan (%) |",
             "|---|---|---|---|---|---|"]
    for label, rows in results:
        runs, wins = sum(r.runs for r in rows), sum(r.successes for r in rows)
        caught = sum(r.outcomes.get("nav fault", 0) for r in rows)
        bad = sum(r.outcomes.get("crash", 0) + r.outcomes.get("geofence", 0) for r in rows)
        g = suite_graded(rows)
        within = g.get("path_within_3m_frac")
        lines.append(f"| {label} | {wins}/{runs} | {caught}/{runs} | {bad}/{runs} | "
                     f"{np.mean([r.final_true_error_m for r in rows]):.2f} | {_fmt(None if within is None else 100 * within, '.0f')} |")
    return "\n".join(lines) + "\n"
