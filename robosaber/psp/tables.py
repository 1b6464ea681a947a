"""Read the plain column tables the pipeline hands to the score-prediction code.

The lead engineer's stages produce pyarrow tables (from DuckDB); tests and notebooks may pass pandas
data frames or plain ``{column: sequence}`` mappings. Everything here reads them through
:func:`columns`, which returns numpy arrays and raises :class:`~robosaber.errors.InputError` naming
the table and the problem, so a malformed table never reaches the model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from robosaber.errors import InputError

TableLike = Any
"""A ``pyarrow.Table``/``RecordBatch``, a pandas ``DataFrame`` or a ``Mapping[str, sequence]``."""


def column_names(table: TableLike) -> list[str]:
    """Names of the columns of a table-like object."""
    if isinstance(table, (pa.Table, pa.RecordBatch)):
        return list(table.column_names)
    if isinstance(table, Mapping):
        return [str(k) for k in table.keys()]
    names = getattr(table, "columns", None)
    if names is None:
        raise InputError("<table>", f"not a table: {type(table).__name__}")
    return [str(c) for c in names]


def _column(table: TableLike, name: str) -> np.ndarray:
    if isinstance(table, (pa.Table, pa.RecordBatch)):
        col = table.column(name)
        if col.null_count:
            raise ValueError("null values")
        return col.to_numpy(zero_copy_only=False)
    return np.asarray(table[name])


def columns(
    table: TableLike,
    required: Sequence[str],
    *,
    source: str,
    optional: Sequence[str] = (),
    numeric: Sequence[str] = (),
    allow_nan: Sequence[str] = (),
) -> dict[str, np.ndarray]:
    """The ``required`` (and present ``optional``) columns of ``table`` as 1-D numpy arrays.

    ``numeric`` columns are converted to float64 and must be finite (or NaN, for those also in
    ``allow_nan``, e.g. an undefined correlation in a results table). ``source`` names the table in
    error messages (e.g. ``"human_scores"``).
    """
    names = set(column_names(table))
    missing = [c for c in required if c not in names]
    if missing:
        raise InputError(source, f"missing column(s) {missing}; has {sorted(names)}")
    out: dict[str, np.ndarray] = {}
    for name in [*required, *(c for c in optional if c in names)]:
        try:
            arr = _column(table, name)
        except ValueError as exc:
            raise InputError(source, f"column {name!r}: {exc}") from None
        if arr.ndim != 1:
            raise InputError(source, f"column {name!r} is not one-dimensional")
        if name in numeric:
            try:
                arr = arr.astype(np.float64)
            except (TypeError, ValueError):
                raise InputError(source, f"column {name!r} is not numeric") from None
            ok = np.isfinite(arr) | (np.isnan(arr) if name in allow_nan else False)
            if not np.all(ok):
                raise InputError(source, f"column {name!r} has non-finite values")
        out[name] = arr
    lengths = {len(a) for a in out.values()}
    if len(lengths) > 1:
        raise InputError(source, f"columns have different lengths {sorted(lengths)}")
    return out


def as_str(values: np.ndarray) -> np.ndarray:
    """Identifiers as a numpy array of Python ``str`` (ids may arrive as ints or strings)."""
    return np.asarray([str(v) for v in values.tolist()], dtype=object)
