"""Evaluation reports: Markdown tables, matplotlib figures, ``report.md`` and rerun recordings.

Everything here renders an evaluation document (the ``metrics.json`` dict of
:mod:`simvo.jobs.evaluate`) and trajectories; nothing computes metrics.

Layer 2 of the package (README "Layout"): imports only its own layer and layers 0-1;
`tests/test_layers.py` checks it.
"""

from simvo.report.plots import estimator_styles, plot_drift_per_length, plot_positions_error, plot_trajectory_views
from simvo.report.report_md import write_report_md
from simvo.report.tables import per_length_table, per_trajectory_table, summary_table

__all__ = [
    "estimator_styles",
    "per_length_table",
    "per_trajectory_table",
    "plot_drift_per_length",
    "plot_positions_error",
    "plot_trajectory_views",
    "summary_table",
    "write_report_md",
]
