"""Strict JSON loading and typed field access for map files.

Every failure is an :class:`InputError` naming the file and the field. Missing numeric fields read
as 0, as the game's deserialiser does (docs/map-formats.md section 15 item 7), and are counted into one warning
per field so a file with thousands of defaulted values yields one line, not thousands.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from typing import Any

from robosaber.errors import InputError

_BIG = 2**53
_INT_LIMIT = 2**31


def _short(v: Any) -> str:
    """A value for an error message, cut to a readable length."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name} is not valid JSON")


def load_json(data: bytes, source: str) -> dict[str, Any]:
    """Parse a map file (UTF-8 JSON, optional BOM) into a dict; NaN/Infinity literals are rejected."""
    try:
        obj = json.loads(data, parse_constant=_reject_constant)
    except RecursionError:
        raise InputError(source, "malformed JSON: nested too deeply") from None
    except UnicodeDecodeError as e:
        raise InputError(source, f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    except json.JSONDecodeError as e:
        raise InputError(source, f"malformed JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    except ValueError as e:
        raise InputError(source, f"malformed JSON: {e}") from None
    if not isinstance(obj, dict):
        raise InputError(source, f"top level is a JSON {type(obj).__name__}, expected an object")
    return obj


class Fields:
    """Typed reads from the JSON objects of one file, with defaulting counted for a warning."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.defaulted: Counter[str] = Counter()

    def fail(self, problem: str) -> InputError:
        return InputError(self.source, problem)

    def obj(self, value: Any, where: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(f"{where} is a {type(value).__name__}, expected an object")
        return value

    def array(self, doc: dict[str, Any], key: str, where: str = "") -> list[Any]:
        """``doc[key]`` as a list; missing or null means empty."""
        v = doc.get(key)
        if v is None:
            return []
        if not isinstance(v, list):
            raise self.fail(f"{where or key} is a {type(v).__name__}, expected an array")
        return v

    def num(self, o: dict[str, Any], key: str, where: str, default: float = 0.0) -> float:
        """A finite number; missing -> ``default`` (counted)."""
        v = o.get(key)
        t = type(v)
        # Fast paths for the common cases; everything else goes through the careful checks.
        if t is float and v - v == 0.0:
            return v
        if t is int and -_BIG < v < _BIG:
            return float(v)
        if v is None:
            self.defaulted[key] += 1
            return default
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(f"{where}: {key} is {_short(v)}, expected a number")
        try:
            f = float(v)
        except OverflowError:
            f = math.inf
        if not math.isfinite(f):
            raise self.fail(f"{where}: {key} is {_short(v)}, not a finite number")
        return f

    def int(self, o: dict[str, Any], key: str, where: str, default: int = 0) -> int:
        """An integral number (``2.0`` is accepted as 2) within +-2**31; missing -> ``default`` (counted)."""
        v = o.get(key)
        if type(v) is int and -_INT_LIMIT <= v <= _INT_LIMIT:
            return v
        f = self.num(o, key, where, float(default))
        if f != int(f):
            raise self.fail(f"{where}: {key} is {_short(o[key])}, expected an integer")
        if abs(f) > _INT_LIMIT:
            raise self.fail(f"{where}: {key} is {_short(o[key])}, out of range")
        return int(f)

    def opt_num(self, o: dict[str, Any], key: str, where: str) -> float | None:
        """A finite number or None when missing (not counted)."""
        if o.get(key) is None:
            return None
        return self.num(o, key, where)

    def str(self, o: dict[str, Any], key: str, where: str, default: str = "") -> str:
        v = o.get(key)
        if v is None:
            return default
        if not isinstance(v, str):
            raise self.fail(f"{where}: {key} is {_short(v)}, expected a string")
        return v

    def warnings(self, what: str) -> list[str]:
        """One warning per defaulted field."""
        return [f"{self.source}: {n} {what} without {k}, read as the default" for k, n in sorted(self.defaulted.items())]


def version_of(doc: dict[str, Any], source: str) -> tuple[str, tuple[int, int]]:
    """The file's version string (``_version`` or ``version``) and its (major, minor)."""
    v = doc.get("_version", doc.get("version"))
    if v is None:
        raise InputError(source, "no _version or version field")
    if not isinstance(v, str):
        raise InputError(source, f"version is {_short(v)}, expected a string like '2.0.0'")
    parts = v.strip().split(".")
    try:
        major = int(parts[0])
        minor = int(parts[1]) if len(parts) > 1 else 0
    except ValueError:
        raise InputError(source, f"unparseable version {_short(v)}") from None
    return v, (major, minor)
