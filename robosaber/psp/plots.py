"""PNG figures of the score-prediction experiments (paper Figs. 5, 6, 13).

Figures are drawn with matplotlib's object API on the Agg canvas (no pyplot, no display, no global
state), so they are safe in worker processes. Inputs are the tables of
:mod:`robosaber.psp.experiments`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from robosaber.errors import InputError
from robosaber.psp.evaluate import pearson_r
from robosaber.psp.tables import TableLike, as_str, columns


def new_figure(width_in: float = 5.0, height_in: float = 3.5) -> Figure:
    """A figure attached to an Agg canvas (size in inches)."""
    fig = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG (creating the folder) and return the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out


def _metric_rows(table: TableLike, metric: str, source: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    cols = columns(table, ["configuration", "metric", "value", "standard_error"], source=source,
                   numeric=["value", "standard_error"], allow_nan=["value", "standard_error"])
    keep = as_str(cols["metric"]) == metric
    if not keep.any():
        raise InputError(source, f"no rows with metric {metric!r}")
    return as_str(cols["configuration"][keep]).tolist(), cols["value"][keep], cols["standard_error"][keep]


def plot_scatter(table: TableLike, path: str | Path, title: str = "Predicted vs true normalised scores") -> Path:
    """Fig. 5: predicted against true normalised score, with the identity line and Pearson r."""
    cols = columns(table, ["predicted", "truth"], source="scatter_data", numeric=["predicted", "truth"])
    pred, truth = cols["predicted"], cols["truth"]
    fig = new_figure(4.5, 4.5)
    ax = fig.add_subplot()
    ax.scatter(truth, pred, s=6, alpha=0.4, edgecolors="none")
    lo, hi = float(min(truth.min(), pred.min())), float(max(truth.max(), pred.max()))
    ax.plot([lo, hi], [lo, hi], color="grey", lw=1, ls="--")
    r = pearson_r(pred, truth)
    ax.set_title(f"{title}\nPearson r = {r:.3f} (n = {truth.size})", fontsize=9)
    ax.set_xlabel("true score (quantile-normalised)")
    ax.set_ylabel("predicted score (quantile-normalised)")
    return save_png(fig, path)


def _intervals(table: TableLike, metric: str, value: np.ndarray) -> np.ndarray | None:
    """Asymmetric error bars (2, n) from ``ci_low`` / ``ci_high`` when the table has them (for every
    row of ``metric``; other metrics' rows may lack one, e.g. the correlation of a single fit)."""
    if isinstance(table, (pa.Table, pa.RecordBatch)) and "metric" in table.column_names:
        table = table.filter(pc.equal(table.column("metric"), metric))
    try:
        cols = columns(table, ["metric"], source="diversity_ablation", optional=["ci_low", "ci_high"])
    except InputError:  # a row of this metric without an interval: no error bars
        return None
    if "ci_low" not in cols or "ci_high" not in cols:
        return None
    keep = as_str(cols["metric"]) == metric
    lo = np.asarray([np.nan if v is None else float(v) for v in cols["ci_low"][keep].tolist()])
    hi = np.asarray([np.nan if v is None else float(v) for v in cols["ci_high"][keep].tolist()])
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    return np.stack([np.maximum(value - lo, 0.0), np.maximum(hi - value, 0.0)])


def plot_ablation(table: TableLike, path: str | Path, metric: str = "mse") -> Path:
    """Fig. 6: one bar per population configuration; error caps are the bootstrap intervals when the
    table has them (``ci_low`` / ``ci_high``), else the standard errors over fits."""
    names, value, se = _metric_rows(table, metric, "diversity_ablation")
    err = _intervals(table, metric, value)
    fig = new_figure(5.5, 3.5)
    ax = fig.add_subplot()
    ax.bar(np.arange(len(names)), value, yerr=se if err is None else err, capsize=4, color="tab:blue")
    ax.set_xticks(np.arange(len(names)), names, rotation=20, ha="right")
    ax.set_ylabel("MSE (novel maps)" if metric == "mse" else metric)
    ax.set_title("Robo-Saber population diversity vs prediction error", fontsize=9)
    return save_png(fig, path)


def plot_embedding_sweep(table: TableLike, path: str | Path, metric: str = "mse") -> Path:
    """Fig. 13: metric against embedding size (log2 axis), error bars = standard errors."""
    names, value, se = _metric_rows(table, metric, "embedding_sweep")
    try:
        sizes = np.asarray([int(n) for n in names])
    except ValueError:
        raise InputError("embedding_sweep", f"configurations must be embedding sizes, got {names}") from None
    fig = new_figure(4.5, 3.5)
    ax = fig.add_subplot()
    ax.errorbar(sizes, value, yerr=se, marker="o", capsize=4)
    ax.set_xscale("log", base=2)
    ax.set_xticks(sizes, [str(s) for s in sizes])
    ax.set_xlabel("embedding size")
    ax.set_ylabel("MSE (novel maps)" if metric == "mse" else metric)
    ax.set_title("DeepFM error vs embedding size", fontsize=9)
    return save_png(fig, path)
