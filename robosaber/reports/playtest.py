"""The playtest report for map designers: how Robo-Saber did on a map and who will find it hard.

:func:`render_playtest_report` writes ``index.html`` plus its figures (``figures/*.png``) into
``out_dir``: the map's metadata, the agents' score distribution, the miss rate along the song with
the hardest sections (where agents miss most) in a table, the predicted score of each player profile
(from :func:`robosaber.psp.profiles.predict_profiles`), and an optional clip of a simulated play.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robosaber.errors import InputError
from robosaber.psp.tables import TableLike, as_str, columns
from robosaber.reports import figures, html, sections
from robosaber.reports.agents import agents_table

CLIP_TYPES = {".gif": "image", ".mp4": "video/mp4", ".webm": "video/webm"}


def _check_clip(clip_path: str | Path) -> str:
    src = Path(clip_path)
    kind = CLIP_TYPES.get(src.suffix.lower())
    if kind is None:
        raise InputError(str(src), f"unsupported clip type {src.suffix!r}; expected one of {sorted(CLIP_TYPES)}")
    if not src.is_file():
        raise InputError(str(src), "clip file does not exist")
    return kind


def _copy_clip(clip_path: str | Path, out_dir: Path) -> Path:
    src = Path(clip_path)
    dest = out_dir / f"clip{src.suffix.lower()}"
    if src.resolve() != dest.resolve():
        shutil.copyfile(src, dest)
    return dest


def _clip_html(clip_path: str | Path, out_dir: Path, video: str | Path | None = None) -> str:
    kind = _check_clip(clip_path)
    dest = _copy_clip(clip_path, out_dir)
    if kind == "image":
        media = f'<img class="figure" alt="simulated play" src="{html.esc(dest.name)}">'
    else:
        media = f'<video controls loop muted width="640"><source src="{html.esc(dest.name)}" type="{kind}"></video>'
    if video is not None:
        _check_clip(video)
        v = _copy_clip(video, out_dir)
        media += f'<p><a href="{html.esc(v.name)}">The same clip as {html.esc(v.suffix[1:].upper())}</a></p>'
    return f"<h2>Simulated play</h2>{media}"


def render_playtest_report(
    out_dir: str | Path,
    *,
    map_meta: Mapping[str, Any],
    agent_scores: TableLike,
    per_note_outcomes: TableLike,
    predictions: TableLike,
    hardest_sections: TableLike | None = None,
    clip_path: str | Path | None = None,
    synthetic: bool = False,
    window_s: float = 5.0,
    top_sections: int = 10,
    highlight_top: int = 3,
    score_label: str = "score",
    agents: Sequence[Mapping[str, Any]] | None = None,
    clip_video: str | Path | None = None,
) -> Path:
    """Write the playtest report and return the path of its ``index.html``.

    * ``map_meta``: facts shown at the top (e.g. title, artist, mapper, difficulty, hash, NJS,
      notes per second); ``title`` (or ``map_id``) names the page.
    * ``agent_scores``: one row per agent run with ``score`` (optionally ``agent_id``, ``seed``).
    * ``per_note_outcomes``: note outcomes of the agent runs (see :mod:`robosaber.reports.sections`).
    * ``predictions``: ``profile, predicted_score`` (e.g. the output of ``predict_profiles``).
    * ``hardest_sections``: precomputed sections table; by default computed here with ``window_s``.
    * ``clip_path``: a ``.gif``, ``.mp4`` or ``.webm`` clip, copied next to the page and shown;
      ``clip_video``: the same clip as a video file, copied too and linked under it.
    * ``synthetic``: show the synthetic-data banner.
    * ``agents``: per-run entries (:func:`robosaber.reports.agents.agent_entries`), shown as a table
      with the failed runs marked.
    * ``top_sections`` rows of the hardest-sections table; the first ``highlight_top`` are red in
      the miss-rate plot.
    """
    if clip_path is not None:
        _check_clip(clip_path)
    out = Path(out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    title = str(map_meta.get("title") or map_meta.get("map_id") or "Untitled map")

    scores = columns(agent_scores, ["score"], source="agent_scores", numeric=["score"])["score"]
    all_sections = sections.section_miss_rates(per_note_outcomes, window_s, song_length_s=map_meta.get("duration_s"))
    hardest = hardest_sections if hardest_sections is not None else sections.hardest_sections(per_note_outcomes, window_s, top_sections)
    hard_rows = columns(hardest, ["start_s", "end_s", "miss_rate"], source="hardest_sections",
                        optional=["section", "n_attempts", "n_miss", "n_bad"], numeric=["start_s", "end_s", "miss_rate"])
    pred = columns(predictions, ["profile", "predicted_score"], source="predictions", numeric=["predicted_score"],
                   optional=["n_players", "predicted_z"])
    profiles = as_str(pred["profile"]).tolist()

    highlight = {int(s) for s in hard_rows["section"][:highlight_top].tolist()} if "section" in hard_rows else None
    f_scores = figures.plot_score_distribution(scores, fig_dir / "agent_scores.png", score_label)
    f_sections = figures.plot_section_miss_rates(all_sections, fig_dir / "section_miss_rates.png", highlight)
    f_profiles = figures.plot_profile_predictions(profiles, pred["predicted_score"], fig_dir / "profile_predictions.png",
                                                  f"predicted {score_label}")

    meta_rows = [{"key": str(k), "value": v} for k, v in map_meta.items()]
    summary = {
        "runs": int(scores.size),
        "mean": float(np.mean(scores)),
        "median": float(np.median(scores)),
        "min": float(np.min(scores)),
        "max": float(np.max(scores)),
    }
    hard_table = [{k: (v[i].item() if hasattr(v[i], "item") else v[i]) for k, v in hard_rows.items()} for i in range(len(hard_rows["start_s"]))]
    pred_table = [{k: (v[i].item() if hasattr(v[i], "item") else v[i]) for k, v in pred.items()} for i in range(len(profiles))]

    parts = [
        "<h2>Map</h2>",
        html.table(meta_rows, [("key", "field"), ("value", "value")], "map-meta"),
        "<h2>Robo-Saber scores</h2>",
        html.table([summary], [(k, k) for k in summary], "score-summary"),
        html.png_figure(f_scores, "Distribution of the agents' scores on this map.", "agent score histogram"),
        *(["<h3>Every run</h3>", agents_table(agents),
           f"<p>{sum(bool(e.get('failed')) for e in agents)} of {len(agents)} run(s) failed (shaded). A physics "
           "run fails when the body falls, as a player who falls fails the level; resets are teleports back "
           "onto the reference, which real play does not have.</p>"] if agents else []),
        "<h2>Hardest sections</h2>",
        html.png_figure(f_sections, f"Miss rate per {window_s:g} s section of the song; the {highlight_top} hardest in red.", "miss rate along the song"),
        html.table(hard_table, [(k, h) for k, h in (("start_s", "from (s)"), ("end_s", "to (s)"), ("n_attempts", "note attempts"),
                                                     ("n_bad", "bad cuts"), ("n_miss", "misses"), ("miss_rate", "miss rate"))
                                if k in hard_rows], "hardest-sections"),
        "<h2>Predicted scores by player profile</h2>",
        html.png_figure(f_profiles, "Personalised score prediction (DeepFM) for groups of players.", "predicted score per profile"),
        html.table(pred_table, [(k, h) for k, h in (("profile", "profile"), ("n_players", "players"), ("predicted_score", f"predicted {score_label}"),
                                                     ("predicted_z", "predicted z")) if k in pred], "profile-predictions"),
    ]
    if clip_path is not None:
        parts.append(_clip_html(clip_path, out, clip_video))
    index = out / "index.html"
    index.write_text(html.page(f"Playtest report: {title}", parts, synthetic), encoding="utf-8")
    return index
