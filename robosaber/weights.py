"""Loading model files safely: tensors and plain values only, never code.

``torch.load(..., weights_only=False)`` unpickles arbitrary objects, so a crafted ``.pt`` file (a
``--model`` path, or a checkpoint in a lake resumed by default) runs whatever it holds.
:func:`load_weights` loads with ``weights_only=True``: tensors, dicts, lists, tuples, strings,
numbers, booleans and None (what every Robo-Saber model and checkpoint holds: state dicts, RNG
states, configs as plain dicts). Anything else is refused with :class:`ModelFileError`, naming the
file; nothing in it runs.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import torch

from robosaber.errors import InputError


class ModelFileError(InputError):
    """A model or checkpoint file that cannot be loaded as weights only."""


def load_weights(path: str | Path, map_location: str | torch.device | None = "cpu") -> dict[str, Any]:
    """The top-level dict of the model file ``path``, loaded weights-only (see module docstring).

    Raises :class:`ModelFileError` for a file that holds anything but tensors and plain values, is
    not a torch file, or whose top level is not a dict.
    """
    p = Path(path)
    if not p.is_file():
        raise ModelFileError(str(p), "model file does not exist")
    try:
        blob = torch.load(p, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        raise ModelFileError(
            str(p),
            "refused: the file holds Python objects other than tensors and plain values, which could run "
            f"code when loaded ({_refused_global(exc)}); model files are loaded weights-only",
        ) from None
    except Exception as exc:  # noqa: BLE001 - the weights-only unpickler fails on garbage in many ways
        text = str(exc).strip().splitlines()
        raise ModelFileError(str(p), f"not a readable torch model file ({type(exc).__name__}: {text[0][:200] if text else ''})") from None
    if not isinstance(blob, dict):
        raise ModelFileError(str(p), f"expected a dict of weights and settings at the top level, found {type(blob).__name__}")
    return blob


def _refused_global(exc: Exception) -> str:
    """The line of torch's message that names what it refused (e.g. ``Unsupported global: posix.system``)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    for ln in lines:
        if "GLOBAL" in ln or "Unsupported" in ln or "unsupported" in ln:
            return ln[:300]
    return lines[0][:300] if lines else type(exc).__name__
