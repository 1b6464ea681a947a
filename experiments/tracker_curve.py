"""The tracker's training curve against wall time, from the ``metrics.jsonl`` of one or more runs.

Each run's iterations are laid end to end (a resumed run continues the previous one's wall clock);
the plot shows the training-set position errors (head, left and right saber, metres, mean per
iteration, smoothed over ``--window`` iterations) and terminations per world-minute against the
cumulative wall time in minutes, and the table printed gives the same numbers per block of
iterations (for the model card)::

    python -m experiments.tracker_curve RUN1/metrics.jsonl RUN2/metrics.jsonl --out curve.png --label "2-core CPU"
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def load(paths: list[Path]) -> dict[str, np.ndarray]:
    """Iterations of the runs in order: ``wall_min`` (cumulative wall time, minutes), the errors,
    ``term_per_min`` (terminations per world-minute of simulated play, 30 Hz control)."""
    rows = [json.loads(line) for p in paths for line in p.read_text().splitlines() if line.strip()]
    if not rows:
        raise SystemExit("no iterations in " + ", ".join(map(str, paths)))
    wall = np.cumsum([r["iter_s"] for r in rows]) / 60.0
    steps = np.array([r["steps_per_s"] * r["rollout_s"] for r in rows])  # control steps of the iteration
    return {"wall_min": wall, "iteration": np.array([r["iteration"] for r in rows]),
            "head": np.array([r["pos_err_head"] for r in rows]), "left": np.array([r["pos_err_left"] for r in rows]),
            "right": np.array([r["pos_err_right"] for r in rows]),
            "term_per_min": np.array([r["terminations"] for r in rows]) / (steps / 30.0 / 60.0)}


def _smooth(x: np.ndarray, k: int) -> np.ndarray:
    k = max(1, min(k, len(x)))
    return np.convolve(x, np.ones(k) / k, mode="valid")


def plot(c: dict[str, np.ndarray], out: Path, window: int, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.2), dpi=100)
    t = _smooth(c["wall_min"], window)
    for k in ("head", "left", "right"):
        ax.plot(t, _smooth(c[k], window), label=f"{k} (m)")
    ax.set_xlabel(f"wall time (min){', ' + label if label else ''}")
    ax.set_ylabel("training error (m)")
    ax2 = ax.twinx()
    ax2.plot(t, _smooth(c["term_per_min"], window), "k:", label="terminations / world-min")
    ax2.set_ylabel("terminations / world-min")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out)


def table(c: dict[str, np.ndarray], blocks: int) -> str:
    """Markdown rows: iterations, wall minutes at the block's end, mean errors, terminations."""
    rows = ["| iterations | wall min | head | left | right | terminations/min |", "|---|---|---|---|---|---|"]
    for idx in np.array_split(np.arange(len(c["iteration"])), max(1, blocks)):
        if len(idx) == 0:
            continue
        it = c["iteration"][idx]
        rows.append(f"| {it[0]}-{it[-1]} | {c['wall_min'][idx[-1]]:.0f} | {c['head'][idx].mean():.3f} | "
                    f"{c['left'][idx].mean():.3f} | {c['right'][idx].mean():.3f} | {c['term_per_min'][idx].mean():.1f} |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("metrics", nargs="+", type=Path, help="metrics.jsonl files, in the order they ran")
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    ap.add_argument("--window", type=int, default=5, help="iterations per smoothing window")
    ap.add_argument("--blocks", type=int, default=4, help="rows of the printed table")
    ap.add_argument("--label", default="", help="what ran it (machine), for the x axis")
    a = ap.parse_args()
    c = load(a.metrics)
    plot(c, a.out, a.window, a.label)
    print(table(c, a.blocks))


if __name__ == "__main__":
    main()
