"""The score-prediction experiments page: Figs. 5, 6 and 13 of the paper plus the baselines.

:func:`render_psp_report` takes the tidy tables of :mod:`robosaber.psp.experiments` and writes
``index.html`` with ``figures/fig5_scatter.png``, ``figures/fig6_ablation.png`` and
``figures/fig13_embedding_sweep.png`` (each only when its table is given).
"""

from __future__ import annotations

from pathlib import Path

from robosaber.errors import InputError
from robosaber.psp.plots import plot_ablation, plot_embedding_sweep, plot_scatter
from robosaber.psp.tables import TableLike, columns
from robosaber.reports import html

_RESULT_COLUMNS = [("configuration", "configuration"), ("mse", "MSE"), ("mse_ci", "95% interval"), ("mse_se", "SE"),
                   ("mse_minus_reference", "MSE - per-player mean"), ("mse_minus_reference_ci", "95% interval"),
                   ("mse_ratio_to_reference", "ratio"), ("pearson_r", "Pearson r"), ("pearson_r_se", "SE"),
                   ("n_fits", "fits"), ("n_splits", "splits"), ("n_pairs", "rows")]
_SPREAD_COLUMNS = [("configuration", "agent"), ("mean_score", "mean score"), ("sd_across_maps", "SD across maps"),
                   ("min_score", "min"), ("max_score", "max"), ("n_pairs", "map difficulties")]


def _num(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def _wide(table: TableLike, source: str) -> list[dict]:
    """One row per configuration with its metrics side by side (``<metric>_ci`` the interval as text),
    in the table's order."""
    names = ["configuration", "metric", "value", "standard_error"]
    if hasattr(table, "to_pylist"):
        records = table.to_pylist()
    else:
        cols = columns(table, names, source=source, optional=["n_fits", "n_pairs", "ci_low", "ci_high", "n_splits"])
        records = [{k: v[i] for k, v in cols.items()} for i in range(len(cols["metric"]))]
    rows: dict[str, dict] = {}
    for r in records:
        missing = [k for k in names if k not in r]
        if missing:
            raise InputError(source, f"missing column(s) {missing}")
        row = rows.setdefault(str(r["configuration"]), {"configuration": str(r["configuration"])})
        metric = str(r["metric"])
        row[metric] = _num(r["value"])
        row[f"{metric}_se"] = _num(r["standard_error"])
        lo, hi = _num(r.get("ci_low")), _num(r.get("ci_high"))
        if lo == lo and hi == hi:
            row[f"{metric}_ci"] = f"[{lo:+.3f}, {hi:+.3f}]" if metric == "mse_minus_reference" else f"[{lo:.3f}, {hi:.3f}]"
        for extra in ("n_fits", "n_pairs", "n_splits"):
            if r.get(extra) is not None:
                row[extra] = int(r[extra])
    keys = {k for cols in (_RESULT_COLUMNS, _SPREAD_COLUMNS) for k, _ in cols}
    return [{**{k: "" for k in keys}, **row} for row in rows.values()]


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
    verdict: str | None = None,
    agent_spread: TableLike | None = None,
) -> Path:
    """Write the experiments page and return the path of its ``index.html``.

    ``notes``: lines shown under the ablation (e.g. which diversity steps were skipped and why);
    ``verdict``: the plain sentence on whether the DeepFM beats the per-player mean
    (:func:`robosaber.psp.protocol.verdict`), shown first; ``agent_spread``: the agents' score spread
    across maps (``experiment='agent_spread'`` rows).
    """
    if all(t is None for t in (ablation, sweep, scatter, baselines)):
        raise InputError("render_psp_report", "no experiment tables given")
    out = Path(out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    parts: list[str] = []
    if verdict:
        parts.append(f"<p class=\"verdict\"><strong>{html.esc(verdict)}</strong></p>")
    parts.append("<p>Errors are on held-out maps (human scores never seen in training) over repeated random map "
                 "splits, each in the quantile-normalised scale of that split's human training scores (one scale "
                 "for every row and ablation step); intervals are 95% paired bootstrap intervals over players and "
                 "maps; SE is over (split, fit seed) fits. The shuffled control trains on agent scores whose map "
                 "labels are permuted; the headroom row reads the held-out truth (other players' mean on the map) "
                 "and bounds what a map effect can add.</p>")
    if scatter is not None:
        f = plot_scatter(scatter, fig_dir / "fig5_scatter.png")
        parts += ["<h2>Predicted vs true scores (Fig. 5)</h2>",
                  html.png_figure(f, "DeepFM predictions against the humans' true scores on novel maps.", "scatter")]
    if ablation is not None:
        f = plot_ablation(ablation, fig_dir / "fig6_ablation.png")
        parts += ["<h2>Population diversity (Fig. 6)</h2>",
                  html.png_figure(f, "MSE as sources of Robo-Saber diversity are added, on one truth scale per split; caps are 95% bootstrap intervals over players and maps.", "ablation"),
                  html.table(_wide(ablation, "ablation"), _RESULT_COLUMNS, "ablation")]
        parts += [f"<p class=\"note\">{html.esc(n)}</p>" for n in notes or []]
    if sweep is not None:
        f = plot_embedding_sweep(sweep, fig_dir / "fig13_embedding_sweep.png")
        parts += ["<h2>Embedding size (Fig. 13)</h2>",
                  html.png_figure(f, "MSE against the DeepFM embedding size; bars are standard errors.", "embedding sweep"),
                  html.table(_wide(sweep, "sweep"), _RESULT_COLUMNS, "sweep")]
    if baselines is not None:
        parts += ["<h2>Baselines and controls</h2>", html.table(_wide(baselines, "baselines"), _RESULT_COLUMNS, "baselines")]
    if agent_spread is not None and getattr(agent_spread, "num_rows", 1):
        parts += ["<h2>Agents' scores across maps</h2>",
                  "<p>Each agent's game-rule score fraction per map difficulty (seeds averaged): an agent whose "
                  "scores barely move across maps carries little information about the maps.</p>",
                  html.table(_wide(agent_spread, "agent_spread"), _SPREAD_COLUMNS, "agent-spread")]
    index = out / "index.html"
    index.write_text(html.page(title, parts, synthetic), encoding="utf-8")
    return index
