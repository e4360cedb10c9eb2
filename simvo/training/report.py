"""Per-epoch training outputs: ``log.csv`` and ``loss_curve.png`` (rewritten whole, atomically)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from simvo.io.atomic import atomic_path, atomic_write_text

LOG_COLUMNS = ("epoch", "train_loss", "val_loss", "best_val_loss", "epochs_without_improvement", "lr",
               "epoch_time_s", "train_segments_per_s")


def write_log_csv(path, history: list[dict]) -> Path:
    """One row per completed epoch (1-based ``epoch``); losses are eq. 3 means per segment."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=LOG_COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for row in history:
        w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
    return atomic_write_text(Path(path), buf.getvalue())


def plot_loss_curve(path, history: list[dict], title: str = "") -> Path:
    """Training and validation loss per epoch (log scale when it spans > 20x), the best epoch marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    epochs = [r["epoch"] for r in history]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.plot(epochs, [r["train_loss"] for r in history], "o-", label="train", ms=3)
    ax.plot(epochs, [r["val_loss"] for r in history], "s-", label="validation", ms=3)
    if history:
        best = min(history, key=lambda r: r["val_loss"])
        ax.axvline(best["epoch"], color="grey", ls=":", label=f"best (epoch {best['epoch']})")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (eq. 3, per segment)")
    values = [v for r in history for v in (r["train_loss"], r["val_loss"]) if v == v]
    if values and min(values) > 0 and max(values) / min(values) > 20:
        ax.set_yscale("log")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)
