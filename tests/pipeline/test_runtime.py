"""Runtime.map: chunks, batched functions, fractional GPUs (a local Ray with a declared GPU)."""

from __future__ import annotations

import pytest

from pipeline.config import RuntimeConfig
from pipeline.runtime import Runtime


def _square_batch(xs: list[int]) -> list[int]:
    return [x * x for x in xs]


def _bad_batch(xs: list[int]) -> list[int]:
    return xs[:-1]


def _gpu_ids_batch(xs: list[int]) -> list[tuple[int, list]]:
    import ray

    return [(x, [str(g) for g in ray.get_gpu_ids()]) for x in xs]


def test_batched_in_process():
    with Runtime(RuntimeConfig(use_ray=False), quiet=True) as rt:
        assert rt.map(_square_batch, range(7), chunk_size=3, batched=True) == [x * x for x in range(7)]
        with pytest.raises(RuntimeError, match="returned 2 results for 3 items"):
            rt.map(_bad_batch, range(3), chunk_size=3, batched=True)


@pytest.mark.slow
def test_fractional_gpu_tasks_on_local_ray(monkeypatch):
    import sys

    import ray
    from ray import cloudpickle

    if ray.is_initialized():
        pytest.skip("a Ray session is already running in this process")
    # Ray workers cannot import pytest's test modules: ship this module's functions by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    with Runtime(RuntimeConfig(num_cpus=2, num_gpus=1), quiet=True) as rt:
        out = rt.map(_gpu_ids_batch, range(8), chunk_size=2, num_cpus=0.25, num_gpus=0.25, batched=True)
        assert [x for x, _ in out] == list(range(8))
        assert all(ids == ["0"] for _, ids in out)  # every task was given (a share of) GPU 0
        with pytest.raises(RuntimeError, match="need 2 GPU"):
            rt.map(_square_batch, range(2), num_gpus=2, batched=True)
