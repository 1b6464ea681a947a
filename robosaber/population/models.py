"""Model files of the population: where a configured path points, and its identity.

An agent's identity holds a model's content hash, never its path, so one agent has one id on every
machine; a released model also has a version label (``generator.json`` beside ``generator.pt``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

#: The project root: configured model paths (``models/...``) are relative to it.
PROJECT_ROOT = Path(__file__).resolve().parents[2]


def resolve_model(path: str | None) -> Path | None:
    """The model file ``path`` names (absolute or relative to the project root), or None if absent.

    A folder means its ``generator.pt`` (the shipped / released weights), else its latest
    ``step_*.pt`` training checkpoint; a file is used as it is.
    """
    if not path:
        return None
    p = Path(path)
    p = p if p.is_absolute() else PROJECT_ROOT / p
    if p.is_file():
        return p
    if p.is_dir():
        if (p / "generator.pt").is_file():
            return p / "generator.pt"
        steps = sorted(f for f in p.glob("step_*.pt") if f.is_file())
        if steps:
            return steps[-1]
    return None


def model_fingerprint(path: Path) -> str:
    """Content hash of a model file: first 12 hex of its SHA-256."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:12]


def model_label(path: Path) -> str:
    """The model's released version (``generator.json`` beside ``generator.pt``) or its content hash."""
    meta = path.parent / "generator.json"
    if path.name == "generator.pt" and meta.is_file():
        try:
            version = json.loads(meta.read_text()).get("version")
        except (OSError, ValueError):
            version = None
        if version:
            return str(version)
    return model_fingerprint(path)
