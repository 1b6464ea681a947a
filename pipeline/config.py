"""Typed pipeline configuration: loaded from a YAML file, overridable with dotted ``--set`` options.

Resolution order (later wins): defaults of the pydantic models -> the config file -> ``--set`` overrides
(``stage_name.option=value`` or ``runtime.num_cpus=2``; values are parsed as YAML scalars, so ``true``,
``3``, ``0.5`` and ``[1, 2]`` get their natural types). Unknown keys are errors, so a typo never passes
silently. Every run records its resolved config (JSON) and its hash in the ``runs`` table.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError


class StrictModel(BaseModel):
    """Base for every config section: unknown keys are refused."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class RuntimeConfig(StrictModel):
    """Where stages run: a local Ray started for the run, or an existing cluster."""

    mode: Literal["local", "cluster"] = "local"
    #: Ray address for cluster mode (``ray://host:10001`` or ``auto``); ``RAY_ADDRESS`` also works.
    address: str | None = None
    #: CPUs for a local Ray; ``None`` = all cores of the machine.
    num_cpus: int | None = None
    #: GPUs for a local Ray; ``None`` = the ones Ray detects.
    num_gpus: int | None = None
    #: Object store size for a local Ray (MiB); the Ray default (30 % of RAM) is too greedy for laptops.
    object_store_mb: int = 512
    #: Run stage tasks in-process without Ray (debugging; the tests of the library use this).
    use_ray: bool = True


class LockConfig(StrictModel):
    """The lake's writer lock (``pipeline.lock``): one writing command per lake at a time."""

    #: How long a second writer waits for the lock before failing (seconds; 0 = fail at once);
    #: the environment variable ``ROBOSABER_LOCK_TIMEOUT_S`` sets it for commands without ``--set``.
    timeout_s: float = Field(default_factory=lambda: float(os.environ.get("ROBOSABER_LOCK_TIMEOUT_S") or 600.0))
    #: Object-store lakes only: a lock whose holder stopped its heartbeat this long ago is stale.
    stale_s: float = 120.0


class VacuumConfig(StrictModel):
    """Removal of files no commit references (left by killed runs)."""

    #: Vacuum at the start of every ``run`` (under the writer lock, so no other writer's files exist).
    on_run: bool = True
    #: Only remove unreferenced files at least this old (seconds).
    older_than_s: float = 0.0


class PipelineConfig(StrictModel):
    """The whole resolved configuration of one ``robosaber`` invocation."""

    lake: str = Field(default="./lake", description="lake root: a folder or a pyarrow filesystem URI")
    #: Local or mounted folder of raw inputs (``robosaber add`` copies there, ``scan_inbox`` lists it);
    #: default ``<lake>/raw``; required for an object-store lake (``s3://...``).
    inbox: str | None = None
    runtime: RuntimeConfig = Field(default_factory=RuntimeConfig)
    lock: LockConfig = Field(default_factory=LockConfig)
    vacuum: VacuumConfig = Field(default_factory=VacuumConfig)
    #: Per-stage options, validated by each stage's own config model when the graph is built.
    stages: dict[str, dict[str, Any]] = Field(default_factory=dict)


#: Top-level keys of the configuration that are not stage names.
GLOBAL_SECTIONS = ("lake", "inbox", "runtime", "lock", "vacuum", "stages")


class ConfigError(ValueError):
    """A configuration file or override that cannot be used."""


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b.c=value`` -> (``["a", "b", "c"]``, parsed value)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} is not of the form key.path=value")
    key, raw = text.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError(f"override {text!r} has an empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: value is not valid YAML ({exc})") from None
    return path, value


def _set_path(data: dict[str, Any], path: list[str], value: Any) -> None:
    cur = data
    for p in path[:-1]:
        nxt = cur.get(p)
        if not isinstance(nxt, dict):
            nxt = {}
            cur[p] = nxt
        cur = nxt
    cur[path[-1]] = value


def load_config(
    path: str | os.PathLike | None = None,
    overrides: list[str] | None = None,
    lake: str | None = None,
) -> PipelineConfig:
    """Resolve the configuration from an optional YAML file, dotted overrides and a lake option.

    An override whose first key is not ``lake``, ``inbox``, ``runtime``, ``lock`` or ``vacuum`` addresses a stage
    (``ingest_maps.max_file_mb=5`` is ``stages.ingest_maps.max_file_mb``).
    """
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            loaded = yaml.safe_load(p.read_text()) or {}
        except FileNotFoundError:
            raise ConfigError(f"config file {p} does not exist") from None
        except yaml.YAMLError as exc:
            raise ConfigError(f"config file {p} is not valid YAML: {exc}") from None
        if not isinstance(loaded, dict):
            raise ConfigError(f"config file {p} must hold a mapping at the top level")
        data = loaded
    for text in overrides or []:
        keys, value = parse_override(text)
        if keys[0] not in GLOBAL_SECTIONS:
            keys = ["stages", *keys]
        _set_path(data, keys, value)
    env_lake = os.environ.get("ROBOSABER_LAKE")
    if lake is not None:
        data["lake"] = lake
    elif env_lake and "lake" not in data:
        data["lake"] = env_lake
    try:
        return PipelineConfig.model_validate(data)
    except ValidationError as exc:
        src = f" in {path}" if path else ""
        raise ConfigError(f"invalid configuration{src}:\n{exc}") from None


def config_hash(obj: Any) -> str:
    """Stable short hash of a JSON-able value (sorted keys)."""
    text = json.dumps(obj, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]
