"""The report figures (PNG, matplotlib Agg canvas via :func:`robosaber.psp.plots.new_figure`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
from matplotlib import colormaps

from robosaber.errors import InputError
from robosaber.psp.plots import new_figure, save_png


def plot_score_distribution(scores: np.ndarray, path: str | Path, score_label: str = "score") -> Path:
    """Histogram of the agents' scores on the map, with the median marked."""
    s = np.asarray(scores, float)
    if s.size == 0:
        raise InputError("agent_scores", "no agent scores to plot")
    fig = new_figure(5.0, 3.2)
    ax = fig.add_subplot()
    ax.hist(s, bins=min(30, max(5, s.size // 3)), color="tab:blue", alpha=0.8)
    med = float(np.median(s))
    ax.axvline(med, color="black", ls="--", lw=1, label=f"median {med:.3g}")
    ax.set_xlabel(score_label)
    ax.set_ylabel("agent runs")
    ax.legend(fontsize=8)
    ax.set_title(f"Robo-Saber score distribution ({s.size} runs)", fontsize=9)
    return save_png(fig, path)


def plot_section_miss_rates(sections: pa.Table, path: str | Path, highlight: set[int] | None = None) -> Path:
    """Miss rate per song section (bars at section start, width = section length), hardest in red."""
    start = sections.column("start_s").to_numpy()
    end = sections.column("end_s").to_numpy()
    rate = np.nan_to_num(sections.column("miss_rate").to_numpy(zero_copy_only=False), nan=0.0)
    idx = sections.column("section").to_numpy()
    colours = ["tab:red" if highlight and int(i) in highlight else "tab:blue" for i in idx]
    fig = new_figure(7.0, 3.0)
    ax = fig.add_subplot()
    ax.bar(start, rate, width=end - start, align="edge", color=colours, edgecolor="white", linewidth=0.5)
    ax.set_xlim(float(start.min()), float(end.max()))
    ax.set_ylim(0, max(0.05, float(rate.max()) * 1.1))
    ax.set_xlabel("song time (s)")
    ax.set_ylabel("miss rate (bad cuts + misses)")
    ax.set_title("Where the agents miss along the song", fontsize=9)
    return save_png(fig, path)


def plot_profile_predictions(profiles: list[str], scores: np.ndarray, path: str | Path, score_label: str = "predicted score") -> Path:
    """The predicted score of each player profile on the map, one row per profile."""
    if not profiles:
        raise InputError("predictions", "no profiles to plot")
    fig = new_figure(5.5, max(2.2, 0.32 * len(profiles) + 1.0))
    ax = fig.add_subplot()
    y = np.arange(len(profiles))
    # Dots, not bars: scores cluster near the top of the range, so the axis cannot start at zero.
    ax.plot(scores, y, "o", color="tab:green")
    for yi, s in zip(y, scores):
        ax.annotate(f"{s:.3g}", (s, yi), textcoords="offset points", xytext=(6, -3), fontsize=7)
    ax.set_yticks(y, profiles)
    ax.invert_yaxis()
    ax.grid(axis="x", alpha=0.3)
    lo, hi = float(np.min(scores)), float(np.max(scores))
    pad = max(1e-3, 0.12 * (hi - lo))
    ax.set_xlim(lo - pad, hi + 2 * pad)
    ax.set_xlabel(score_label)
    ax.set_title("Predicted score per player profile", fontsize=9)
    return save_png(fig, path)


def plot_corpus(nps: np.ndarray, score: np.ndarray, skill: np.ndarray, path: str | Path, skill_label: str = "player skill") -> Path:
    """Score against notes per second, one dot per play, coloured by the player's skill."""
    fig = new_figure(6.0, 4.2)
    ax = fig.add_subplot()
    order = np.argsort(skill, kind="stable")  # draw skilled players last so they stay visible
    sc = ax.scatter(nps[order], score[order], c=skill[order], cmap=colormaps["viridis"], s=8, alpha=0.7, edgecolors="none")
    fig.colorbar(sc, ax=ax, label=skill_label)
    ax.set_xlabel("notes per second")
    ax.set_ylabel("score")
    ax.set_title(f"Scores of {score.size} plays vs map note density", fontsize=9)
    return save_png(fig, path)
