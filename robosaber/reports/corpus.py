"""The demo-corpus overview: every play's score against its map's note density, coloured by skill.

:func:`render_corpus_report` writes ``index.html`` and ``figures/corpus_scores.png`` into
``out_dir``. The demo corpus is synthetic, so the banner is on unless the caller says otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robosaber.errors import InputError
from robosaber.psp.evaluate import pearson_r
from robosaber.psp.tables import TableLike, as_str, columns
from robosaber.reports import figures, html


def render_corpus_report(out_dir: str | Path, scores_table: TableLike, synthetic: bool = True, title: str = "Demo corpus") -> Path:
    """Write the corpus report and return the path of its ``index.html``.

    ``scores_table`` has one row per play: ``score``, ``notes_per_second`` (of the map) and
    ``skill`` (of the player, any numeric scale, e.g. mean normalised score); optional ``player_id``
    and ``map_id`` are counted in the summary.
    """
    cols = columns(scores_table, ["score", "notes_per_second", "skill"], source="scores_table",
                   optional=["player_id", "map_id"], numeric=["score", "notes_per_second", "skill"])
    if cols["score"].size == 0:
        raise InputError("scores_table", "no plays")
    out = Path(out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    f = figures.plot_corpus(cols["notes_per_second"], cols["score"], cols["skill"], fig_dir / "corpus_scores.png")
    summary = {"plays": int(cols["score"].size)}
    for key, label in (("player_id", "players"), ("map_id", "maps")):
        if key in cols:
            summary[label] = len(set(as_str(cols[key]).tolist()))
    summary["score vs nps (Pearson r)"] = pearson_r(cols["score"], cols["notes_per_second"])
    summary["score vs skill (Pearson r)"] = pearson_r(cols["score"], cols["skill"])
    summary["median score"] = float(np.median(cols["score"]))
    parts = [
        html.table([summary], [(k, k) for k in summary], "corpus-summary"),
        html.png_figure(f, "Score of each play against the map's notes per second, coloured by player skill.", "score vs notes per second"),
    ]
    index = out / "index.html"
    index.write_text(html.page(title, parts, synthetic), encoding="utf-8")
    return index
