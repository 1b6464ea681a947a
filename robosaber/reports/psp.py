"""The score-prediction experiments page: Figs. 5, 6 and 13 of the paper plus the baselines.

:func:`render_psp_report` takes the tidy tables of :mod:`robosaber.psp.experiments` and writes
``index.html`` with ``figures/fig5_scatter.png``, ``figures/fig6_ablation.png`` and
``figures/fig13_embedding_sweep.png`` (each only when its table is given).
"""

from __future__ import annotations

from pathlib import Path

from robosaber.errors import InputError
from robosaber.psp.plots import plot_ablation, plot_embedding_sweep, plot_scatter
from robosaber.psp.tables import TableLike, as_str, columns
from robosaber.reports import html

_RESULT_COLUMNS = [("configuration", "configuration"), ("mse", "MSE"), ("mse_se", "SE"), ("pearson_r", "Pearson r"),
                   ("pearson_r_se", "SE"), ("n_fits", "fits"), ("n_pairs", "pairs")]


def _wide(table: TableLike, source: str) -> list[dict]:
    """One row per configuration with MSE and r side by side, in the table's order."""
    cols = columns(table, ["configuration", "metric", "value", "standard_error"], source=source,
                   optional=["n_fits", "n_pairs"], numeric=["value", "standard_error"],
                   allow_nan=["value", "standard_error"])
    rows: dict[str, dict] = {}
    for i, name in enumerate(as_str(cols["configuration"]).tolist()):
        row = rows.setdefault(name, {"configuration": name})
        metric = str(cols["metric"][i])
        row[metric] = float(cols["value"][i])
        row[f"{metric}_se"] = float(cols["standard_error"][i])
        for extra in ("n_fits", "n_pairs"):
            if extra in cols:
                row[extra] = int(cols[extra][i])
    return list(rows.values())


def render_psp_report(
    out_dir: str | Path,
    *,
    ablation: TableLike | None = None,
    sweep: TableLike | None = None,
    scatter: TableLike | None = None,
    baselines: TableLike | None = None,
    synthetic: bool = False,
    title: str = "Personalised score prediction",
    notes: list[str] | None = None,
) -> Path:
    """Write the experiments page and return the path of its ``index.html``.

    ``notes``: lines shown under the ablation (e.g. which diversity steps were skipped and why).
    """
    if all(t is None for t in (ablation, sweep, scatter, baselines)):
        raise InputError("render_psp_report", "no experiment tables given")
    out = Path(out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    parts: list[str] = ["<p>Errors are on the novel maps (human scores never seen in training), in the "
                        "quantile-normalised score space; standard errors are over repeated fits.</p>"]
    if scatter is not None:
        f = plot_scatter(scatter, fig_dir / "fig5_scatter.png")
        parts += ["<h2>Predicted vs true scores (Fig. 5)</h2>",
                  html.png_figure(f, "DeepFM predictions against the humans' true scores on novel maps.", "scatter")]
    if ablation is not None:
        f = plot_ablation(ablation, fig_dir / "fig6_ablation.png")
        parts += ["<h2>Population diversity (Fig. 6)</h2>",
                  html.png_figure(f, "MSE as sources of Robo-Saber diversity are added; caps are standard errors.", "ablation"),
                  html.table(_wide(ablation, "ablation"), _RESULT_COLUMNS, "ablation")]
        parts += [f"<p class=\"note\">{html.esc(n)}</p>" for n in notes or []]
    if sweep is not None:
        f = plot_embedding_sweep(sweep, fig_dir / "fig13_embedding_sweep.png")
        parts += ["<h2>Embedding size (Fig. 13)</h2>",
                  html.png_figure(f, "MSE against the DeepFM embedding size; bars are standard errors.", "embedding sweep"),
                  html.table(_wide(sweep, "sweep"), _RESULT_COLUMNS, "sweep")]
    if baselines is not None:
        parts += ["<h2>Baselines</h2>", html.table(_wide(baselines, "baselines"), _RESULT_COLUMNS, "baselines")]
    index = out / "index.html"
    index.write_text(html.page(title, parts, synthetic), encoding="utf-8")
    return index
