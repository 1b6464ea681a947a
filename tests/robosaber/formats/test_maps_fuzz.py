"""Fuzzing: mutated map JSON, file bytes and zip bytes may fail, but only ever with InputError."""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robosaber.errors import InputError
from robosaber.formats import mapgen
from robosaber.formats.maps import map_tables, read_map

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

BASES = {v: mapgen.generate_map(5, difficulties=("Expert",), version=v, duration_s=12) for v in mapgen.VERSIONS}

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats(allow_nan=False, allow_infinity=False)
    | st.sampled_from([0, 1, 2, 3, 4, 8, 9, -1, 1000, 4001, 0.5, 1e308]) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)


def _read(files: dict[str, bytes]) -> None:
    with tempfile.TemporaryDirectory() as d:
        mapgen.write_map_folder(files, d)
        _expect_only_input_error(Path(d))


def _expect_only_input_error(path: Path) -> None:
    try:
        m = read_map(path, max_file_bytes=2_000_000, max_total_bytes=8_000_000)
    except InputError:
        return
    map_tables(m)  # a map that reads must also tabulate


def _mutate(doc, data, depth=0):
    """Replace or delete one value somewhere inside ``doc`` (drawn by hypothesis)."""
    if isinstance(doc, dict) and doc:
        key = data.draw(st.sampled_from(sorted(doc)))
        action = data.draw(st.sampled_from(["replace", "delete", "descend"]))
        if action == "delete":
            del doc[key]
        elif action == "replace" or depth > 4 or not isinstance(doc[key], (dict, list)):
            doc[key] = data.draw(json_values)
        else:
            _mutate(doc[key], data, depth + 1)
    elif isinstance(doc, list) and doc:
        i = data.draw(st.integers(0, len(doc) - 1))
        if isinstance(doc[i], (dict, list)) and data.draw(st.booleans()):
            _mutate(doc[i], data, depth + 1)
        else:
            doc[i] = data.draw(json_values)


@SETTINGS
@given(version=st.sampled_from(mapgen.VERSIONS), data=st.data())
def test_json_mutations(version, data):
    files = dict(BASES[version])
    name = data.draw(st.sampled_from(sorted(files)))
    doc = json.loads(files[name])
    for _ in range(data.draw(st.integers(1, 3))):
        _mutate(doc, data)
    files[name] = json.dumps(doc).encode()
    _read(files)


@SETTINGS
@given(version=st.sampled_from(mapgen.VERSIONS), data=st.data())
def test_byte_mutations(version, data):
    files = dict(BASES[version])
    name = data.draw(st.sampled_from(sorted(files)))
    b = bytearray(files[name])
    for _ in range(data.draw(st.integers(1, 8))):
        i = data.draw(st.integers(0, len(b) - 1))
        op = data.draw(st.sampled_from(["flip", "insert", "delete"]))
        if op == "flip":
            b[i] = data.draw(st.integers(0, 255))
        elif op == "insert":
            b[i:i] = data.draw(st.binary(min_size=1, max_size=4))
        elif len(b) > 1:
            del b[i]
    files[name] = bytes(b)
    _read(files)


def _zip_bytes(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for k, v in files.items():
            zf.writestr(k, v)
    return buf.getvalue()


ZIPS = {v: _zip_bytes(f) for v, f in BASES.items()}


@SETTINGS
@given(version=st.sampled_from(mapgen.VERSIONS), data=st.data())
def test_zip_byte_mutations(version, data):
    b = bytearray(ZIPS[version])
    for _ in range(data.draw(st.integers(1, 6))):
        i = data.draw(st.integers(0, len(b) - 1))
        if data.draw(st.booleans()):
            b[i] = data.draw(st.integers(0, 255))
        else:
            del b[i : i + data.draw(st.integers(1, 16))]
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.zip"
        p.write_bytes(bytes(b))
        _expect_only_input_error(p)


@pytest.mark.parametrize("version", mapgen.VERSIONS)
def test_unmutated_bases_read(version):
    _read(BASES[version])
