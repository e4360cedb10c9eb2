"""Markdown tables of an evaluation document (the ``metrics.json`` of :mod:`simvo.jobs.evaluate`).

* :func:`per_length_table` - paper Table 1 style: one row per segment length, t_rel and r_rel of
  every estimator (segments pooled over all trajectories, as the KITTI devkit's plots do).
* :func:`per_trajectory_table` - paper Table 2 style: one row per trajectory, t_rel, r_rel and
  ATE of every estimator, and the mean over trajectories.
* :func:`summary_table` - one row per estimator (corrupted-input variants are extra rows, paper
  Table 3 style): the means over trajectories of every figure, and beside t_rel the per-pair
  translation-direction and rotation errors (median / mean over every pair of every trajectory,
  :mod:`simvo.metrics.pair_errors`).

Missing values (a trajectory shorter than every segment length) print as ``-``.
"""

from __future__ import annotations

import math


def fmt(value, digits: int = 2) -> str:
    """A number with ``digits`` decimals, or ``-`` for None / NaN."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def _md(header: list[str], rows: list[list[str]], align_right_from: int = 1) -> str:
    sep = [":--" if i < align_right_from else "--:" for i in range(len(header))]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _escape(name: str) -> str:
    return name.replace("|", "\\|")


def _names(doc: dict, include_corrupted: bool) -> list[str]:
    return [n for n, e in doc["estimators"].items() if include_corrupted or e.get("kind") != "model-corrupted"]


def per_length_table(doc: dict, include_corrupted: bool = False) -> str:
    """Table 1 style: rows = segment lengths (+ overall), columns = t_rel [%] and r_rel [deg/100 m] per estimator.

    Corrupted-input variants are left out unless ``include_corrupted`` (they are rows of :func:`summary_table`).
    """
    names = _names(doc, include_corrupted)
    header = ["length [m]"]
    for n in names:
        header += [f"{_escape(n)} t_rel [%]", f"{_escape(n)} r_rel [deg/100m]"]
    rows = []
    for length in doc["settings"]["lengths_m"]:
        key = f"{length:g}"
        row = [key]
        for n in names:
            entry = doc["estimators"][n]["per_length"].get(key)
            row += [fmt(entry and entry["t_rel_percent"]), fmt(entry and entry["r_rel_deg_per_100m"])]
        rows.append(row)
    overall = ["all segments"]
    for n in names:
        pooled = doc["estimators"][n]["pooled"]
        overall += [fmt(pooled["t_rel_percent"]), fmt(pooled["r_rel_deg_per_100m"])]
    rows.append(overall)
    return _md(header, rows)


def per_trajectory_table(doc: dict, include_corrupted: bool = False) -> str:
    """Table 2 style: rows = trajectories (+ mean), columns = t_rel, r_rel, ATE per estimator (clean inputs
    unless ``include_corrupted``)."""
    names = _names(doc, include_corrupted)
    header = ["trajectory", "frames", "path [m]"]
    for n in names:
        header += [f"{_escape(n)} t_rel [%]", f"{_escape(n)} dir err med [deg]", f"{_escape(n)} r_rel [deg/100m]",
                   f"{_escape(n)} ATE [m]"]
    rows = []
    for traj in doc["trajectories"]:
        row = [_escape(traj["name"]), str(traj["num_frames"]), fmt(traj["path_length_m"], 1)]
        for n in names:
            m = doc["estimators"][n]["trajectories"].get(traj["name"])
            row += ([fmt(m["t_rel_percent"]), fmt((m.get("pairs") or {}).get("dir_err_median_deg")),
                     fmt(m["r_rel_deg_per_100m"]), fmt(m["ate_trans_m"], 3)]
                    if m else ["-", "-", "-", "-"])
        rows.append(row)
    mean = ["**mean**", "", ""]
    for n in names:
        mm = doc["estimators"][n]["mean"]
        pooled = doc["estimators"][n].get("pairs") or {}
        mean += [fmt(mm["t_rel_percent"]), fmt(pooled.get("dir_err_median_deg")), fmt(mm["r_rel_deg_per_100m"]),
                 fmt(mm["ate_trans_m"], 3)]
    rows.append(mean)
    return _md(header, rows, align_right_from=1)


def summary_table(doc: dict) -> str:
    """One row per estimator: means over trajectories (corrupted-input variants as extra rows)."""
    header = ["estimator", "input", "t_rel [%]", "pair dir err med / mean [deg]", "pair rot err med / mean [deg]",
              "r_rel [deg/100m]", "ATE [m]", "ATE rot [deg]",
              "RPE [m]", "RPE rot [deg]", "trajectories (with drift / all)"]
    rows = []
    for name, est in doc["estimators"].items():
        m = est["mean"]
        p = est.get("pairs") or {}
        rows.append([
            _escape(est.get("base_name") or name), _escape(est.get("corruption") or "clean"),
            fmt(m["t_rel_percent"]),
            f"{fmt(p.get('dir_err_median_deg'))} / {fmt(p.get('dir_err_mean_deg'))}",
            f"{fmt(p.get('rot_err_median_deg'), 3)} / {fmt(p.get('rot_err_mean_deg'), 3)}",
            fmt(m["r_rel_deg_per_100m"]), fmt(m["ate_trans_m"], 3), fmt(m["ate_rot_deg"]),
            fmt(m["rpe_trans_m"], 4), fmt(m["rpe_rot_deg"], 3),
            f"{m['num_trajectories_with_drift']}/{m['num_trajectories']}",
        ])
    return _md(header, rows, align_right_from=2)
