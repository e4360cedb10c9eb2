"""Evaluation figures (matplotlib's Agg canvas, no pyplot state, written atomically as PNG).

Trajectories are in the KITTI convention: the first camera's frame, x right, y down, z forward.
The top view plots x (right) against z (forward); the side view plots z (forward) against
-y (up). Ground truth is black and dashed; learned models get solid colours, baselines thinner
grey-ish styles.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from simvo.io.atomic import atomic_path
from simvo.trajectory import Trajectory

DPI = 110
_MODEL_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink",
                  "tab:olive", "tab:cyan")
_BASELINE_STYLES = {
    "baseline-zero": dict(color="0.55", linestyle=":", linewidth=1.2, marker="o", markersize=4),
    "baseline-classical": dict(color="tab:gray", linestyle="-.", linewidth=1.2),
}


def estimator_styles(estimators: Mapping[str, Mapping]) -> dict[str, dict]:
    """Matplotlib line styles per estimator name, from its document entry (``kind``, ``base_name``).

    Each model gets its own colour; its corrupted-input variants (kind ``model-corrupted``) reuse
    the base model's colour, dashed; baselines are grey.
    """
    styles: dict[str, dict] = {}
    colours: dict[str, str] = {}
    for name, est in estimators.items():
        kind = est.get("kind", "model")
        if kind.startswith("baseline"):
            styles[name] = dict(_BASELINE_STYLES.get(kind, dict(color="0.4", linestyle="--", linewidth=1.0)))
            continue
        base = est.get("base_name") or name
        if base not in colours:
            colours[base] = _MODEL_COLOURS[len(colours) % len(_MODEL_COLOURS)]
        styles[name] = dict(color=colours[base], linestyle="-" if kind == "model" else (0, (4, 2)),
                            linewidth=1.6 if kind == "model" else 1.2)
    return styles


def _figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")
    return Path(path)


def _plot_view(ax, gt: Trajectory, estimates: Mapping[str, Trajectory], styles: Mapping[str, dict],
               axes_idx: tuple[int, int], signs: tuple[float, float], labels: tuple[str, str], equal: bool) -> None:
    a, b = axes_idx
    sa, sb = signs
    p = gt.positions_xyz
    ax.plot(sa * p[:, a], sb * p[:, b], color="black", linestyle="--", linewidth=1.8, label="ground truth", zorder=5)
    for name, traj in estimates.items():
        q = traj.positions_xyz
        ax.plot(sa * q[:, a], sb * q[:, b], label=name, **styles.get(name, {}))
    ax.plot([0.0], [0.0], marker="s", color="black", markersize=5, linestyle="none")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.grid(True, alpha=0.3)
    if equal:
        ax.set_aspect("equal", adjustable="datalim")
    _legend_below(ax)


def _legend_below(ax) -> None:
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)


def plot_trajectory_views(gt: Trajectory, estimates: Mapping[str, Trajectory], top_path, side_path, *,
                          title: str = "", styles: Mapping[str, dict] | None = None) -> tuple[Path, Path]:
    """Top view (x vs z) and side view (z vs -y) of ground truth and estimates, as two PNGs.

    Args:
        gt: ground-truth trajectory, KITTI convention (metres).
        estimates: name -> estimated trajectory, same frames.
        top_path, side_path: output PNG paths.
        title: figure title (e.g. the trajectory name).
        styles: name -> matplotlib line kwargs (see :func:`estimator_styles`).
    """
    styles = styles or {}
    out = []
    for path, idx, signs, labels, equal, what in (
        (top_path, (0, 2), (1.0, 1.0), ("x [m] (right)", "z [m] (forward)"), True, "top view"),
        (side_path, (2, 1), (1.0, -1.0), ("z [m] (forward)", "-y [m] (up)"), False, "side view"),
    ):
        fig = _figure(6.4, 5.6 if equal else 4.2)
        ax = fig.add_subplot(1, 1, 1)
        _plot_view(ax, gt, estimates, styles, idx, signs, labels, equal)
        ax.set_title(f"{title} - {what}" if title else what, fontsize=9)
        out.append(_save(fig, Path(path)))
    return out[0], out[1]


def plot_drift_per_length(per_length: Mapping[str, Mapping[str, dict | None]], lengths_m, path, *,
                          title: str = "", styles: Mapping[str, dict] | None = None) -> Path:
    """Translation (%) and rotation (deg/100 m) drift against segment length, one line per estimator.

    Args:
        per_length: name -> {length key ("100") -> {"t_rel_percent", "r_rel_deg_per_100m", ...} or None}.
        lengths_m: the segment lengths, metres.
        path: output PNG.
    """
    styles = styles or {}
    fig = _figure(10.0, 4.0)
    ax_t, ax_r = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    lengths = [float(x) for x in lengths_m]
    for name, table in per_length.items():
        xs, ts, rs = [], [], []
        for length in lengths:
            e = table.get(f"{length:g}")
            if e is not None:
                xs.append(length)
                ts.append(e["t_rel_percent"])
                rs.append(e["r_rel_deg_per_100m"])
        st = dict(styles.get(name, {}))
        st.setdefault("marker", "o")
        st["markersize"] = 4
        ax_t.plot(xs, ts, label=name, **st)
        ax_r.plot(xs, rs, label=name, **st)
    for ax, ylabel in ((ax_t, "translation error [%]"), (ax_r, "rotation error [deg/100 m]")):
        ax.set_xlabel("path length [m]")
        ax.set_ylabel(ylabel)
        ax.set_xticks(lengths)
        ax.grid(True, alpha=0.3)
        ax.set_ylim(bottom=0.0)
    handles, labels = ax_t.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", bbox_to_anchor=(0.5, -0.02 - 0.035 * ((len(labels) + 2) // 3)),
               ncol=3, frameon=False)
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, Path(path))


def plot_positions_error(gt: Trajectory, estimates: Mapping[str, Trajectory], path, *, title: str = "",
                         styles: Mapping[str, dict] | None = None) -> Path:
    """Unaligned position error |p_est - p_gt| (metres) against distance travelled, one line per estimator."""
    styles = styles or {}
    fig = _figure(6.4, 3.6)
    ax = fig.add_subplot(1, 1, 1)
    dist = gt.path_lengths_m()
    for name, traj in estimates.items():
        err = np.linalg.norm(traj.positions_xyz - gt.positions_xyz, axis=1)
        ax.plot(dist, err, label=name, **styles.get(name, {}))
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("position error [m]")
    ax.grid(True, alpha=0.3)
    _legend_below(ax)
    if title:
        ax.set_title(title, fontsize=9)
    return _save(fig, Path(path))
