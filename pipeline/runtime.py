"""The Ray runtime stages run on: a local Ray sized to the machine, or an existing cluster.

Stages never call Ray directly; they hand work to :meth:`Runtime.map`, which fans items out as Ray
tasks (or runs them in-process when Ray is off), shows progress, and records which nodes did the work
(the ``runs`` table keeps that list, and the cluster test checks it).

A local Ray is the run's own: it is stopped when the run ends however it ends (normal end, an
exception, Ctrl-C, SIGTERM or SIGHUP, which unwind the run like an exception), its processes are
recorded so that the next local run stops them if the driver was killed outright
(:mod:`pipeline.raycleanup`). A cluster is never stopped: it is not ours.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from typing import Any, Callable, Iterable, Iterator, Sequence

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from pipeline.config import RuntimeConfig

log = logging.getLogger(__name__)


def _run_chunk(fn: Callable[[Any], Any], items: Sequence[Any], batched: bool = False) -> tuple[str, list[Any]]:
    import ray

    node = ray.get_runtime_context().get_node_id()
    return node, _apply(fn, items, batched)


def _apply(fn: Callable[[Any], Any], items: Sequence[Any], batched: bool) -> list[Any]:
    if not batched:
        return [fn(item) for item in items]
    out = list(fn(list(items)))
    if len(out) != len(items):
        raise RuntimeError(f"batched function {getattr(fn, '__name__', fn)} returned {len(out)} results for {len(items)} items")
    return out


def _stream_udf(batch, fn):
    """Ray Data UDF: run ``fn`` on the (pickled) item of a one-row batch, one output row per result."""
    import pickle

    import pyarrow as pa
    import ray

    node = ray.get_runtime_context().get_node_id()
    schema = pa.schema([("i", pa.int64()), ("node", pa.string()), ("done", pa.bool_()), ("payload", pa.binary())])
    for i, item in zip(batch.column("i").to_pylist(), batch.column("item").to_pylist()):
        for r in fn(pickle.loads(item)):
            yield pa.table([[i], [node], [False], [pickle.dumps(r)]], schema=schema)
        yield pa.table([[i], [node], [True], [b""]], schema=schema)


class Runtime:
    """Owns the Ray connection for one ``robosaber`` invocation (use as a context manager)."""

    def __init__(self, config: RuntimeConfig, quiet: bool = False) -> None:
        self.config = config
        self.quiet = quiet
        self._started = False
        self.nodes_used: set[str] = set()
        self._record = None
        self._old_handlers: dict[int, object] = {}

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "Runtime":
        if not self.config.use_ray:
            return self
        import ray

        if ray.is_initialized():
            return self
        address = self.config.address or os.environ.get("RAY_ADDRESS")
        logging.getLogger("ray").setLevel(logging.WARNING)
        if self.config.mode == "cluster" or address:
            ray.init(address=address or "auto", log_to_driver=False, logging_level=logging.WARNING)
        else:
            from pipeline import raycleanup

            raycleanup.reap_stale()
            self._record = raycleanup.SessionRecord()
            self._started = True
            self._catch_signals()
            self._record.begin()
            try:
                ray.init(
                    num_cpus=self.config.num_cpus or os.cpu_count() or 1,
                    num_gpus=self.config.num_gpus,
                    object_store_memory=self.config.object_store_mb * 1024 * 1024,
                    include_dashboard=False,
                    log_to_driver=False,
                    logging_level=logging.WARNING,
                )
            except BaseException:  # interrupted while starting: __exit__ will not run, so stop it here
                try:
                    self.__exit__()
                except Exception as exc:  # noqa: BLE001 - the original error is the one to report
                    log.warning("cleaning up after a failed ray.init: %s", exc)
                raise
            self._catch_signals()  # ray.init installs its own SIGTERM handler; ours also covers SIGHUP
            self._record.attach_session(raycleanup.current_session_dir())
        return self

    def __exit__(self, *exc: object) -> None:
        if self._started:
            import ray

            try:
                ray.shutdown()
            finally:
                self._started = False
                left = self._record.end() if self._record is not None else []
                if left:
                    log.warning("stopped %d Ray process(es) that outlived ray.shutdown(): %s", len(left), left)
                self._restore_signals()

    def _catch_signals(self) -> None:
        """SIGTERM and SIGHUP end the run like an exception, so the lock and Ray are released."""
        if threading.current_thread() is not threading.main_thread():
            return

        def _exit(signum, _frame):
            raise SystemExit(128 + signum)

        for sig in (signal.SIGTERM, signal.SIGHUP):
            old = signal.signal(sig, _exit)
            self._old_handlers.setdefault(sig, old)

    def _restore_signals(self) -> None:
        for sig, old in self._old_handlers.items():
            signal.signal(sig, old)
        self._old_handlers.clear()

    @property
    def uses_ray(self) -> bool:
        if not self.config.use_ray:
            return False
        import ray

        return ray.is_initialized()

    def cluster_nodes(self) -> list[str]:
        if not self.uses_ray:
            return []
        import ray

        return [n["NodeID"] for n in ray.nodes() if n.get("Alive")]

    # ------------------------------------------------------------------ work
    def map(
        self,
        fn: Callable[[Any], Any],
        items: Iterable[Any],
        *,
        desc: str = "working",
        chunk_size: int = 1,
        num_cpus: float = 1.0,
        num_gpus: float = 0.0,
        batched: bool = False,
        max_in_flight: int | None = None,
    ) -> list[Any]:
        """Apply ``fn`` to every item (in parallel on Ray), returning results in input order."""
        items = list(items)
        results: list[Any] = [None] * len(items)
        for i, r in self.imap_unordered(
            fn, items, desc=desc, chunk_size=chunk_size, num_cpus=num_cpus, num_gpus=num_gpus, batched=batched,
            max_in_flight=max_in_flight,
        ):
            results[i] = r
        return results

    def imap_unordered(
        self,
        fn: Callable[[Any], Any],
        items: Iterable[Any],
        *,
        desc: str = "working",
        chunk_size: int = 1,
        num_cpus: float = 1.0,
        num_gpus: float = 0.0,
        batched: bool = False,
        max_in_flight: int | None = None,
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(item))`` as results complete, with at most ``max_in_flight`` chunks out.

        ``fn`` must be a module-level function (picklable). The driver holds only the results in
        flight, so memory stays bounded however many items there are. Each Ray task runs one chunk
        of ``chunk_size`` items with ``num_cpus`` CPUs and ``num_gpus`` GPUs (fractions share a GPU:
        0.25 runs four tasks on one card). ``batched``: ``fn`` takes the chunk's list of items and
        returns one result per item, so a task can batch its items on the GPU.
        """
        items = list(items)
        chunks = [list(range(i, min(i + chunk_size, len(items)))) for i in range(0, len(items), max(1, chunk_size))]
        with self._progress(desc, len(items)) as (progress, task):
            if not self.uses_ray:
                for chunk in chunks:
                    yield from zip(chunk, _apply(fn, [items[i] for i in chunk], batched))
                    self.nodes_used.add("local")
                    progress.advance(task, len(chunk))
                return
            import ray
            from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

            if num_gpus > 0 and ray.cluster_resources().get("GPU", 0) < num_gpus:
                raise RuntimeError(f"{desc}: tasks need {num_gpus} GPU each but the Ray cluster has "
                                   f"{ray.cluster_resources().get('GPU', 0)}")
            remote = ray.remote(num_cpus=num_cpus, num_gpus=num_gpus)(_run_chunk)
            # Deal chunks round-robin over the nodes that have the resource (soft affinity: a busy or
            # dead node's chunk runs elsewhere), so short tasks do not all pile onto the head node.
            res = "GPU" if num_gpus > 0 else "CPU"
            cpu_nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive") and n["Resources"].get(res, 0) > 0]
            limit = max_in_flight or max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
            pending: dict[Any, int] = {}
            next_chunk = 0
            while next_chunk < len(chunks) or pending:
                while next_chunk < len(chunks) and len(pending) < limit:
                    opts = {}
                    if len(cpu_nodes) > 1:
                        node = cpu_nodes[next_chunk % len(cpu_nodes)]
                        opts["scheduling_strategy"] = NodeAffinitySchedulingStrategy(node, soft=True)
                    ref = remote.options(**opts).remote(fn, [items[i] for i in chunks[next_chunk]], batched)
                    pending[ref] = next_chunk
                    next_chunk += 1
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    idx = pending.pop(ref)
                    node, out = ray.get(ref)
                    self.nodes_used.add(node)
                    for i, r in zip(chunks[idx], out):
                        yield i, r
                    progress.advance(task, len(chunks[idx]))

    def stream(
        self,
        fn: Callable[[Any], Iterator[Any]],
        items: Iterable[Any],
        *,
        desc: str = "streaming",
        num_cpus: float = 1.0,
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, result)`` for every result the generator ``fn(item)`` produces, on Ray Data.

        Each item (e.g. a 5 GB user tar) is one Ray Data block processed by a streaming UDF that
        yields one output row per result (e.g. per recording), so neither the worker nor the driver
        ever holds more than the rows in flight; Ray Data's streaming executor applies backpressure.
        Without Ray, ``fn`` runs in-process. ``fn`` and its results must be picklable.
        """
        items = list(items)
        with self._progress(desc, len(items)) as (progress, task):
            if not self.uses_ray or not items:
                for i, it in enumerate(items):
                    for r in fn(it):
                        yield i, r
                    self.nodes_used.add("local")
                    progress.advance(task, 1)
                return
            import pickle

            import ray
            import ray.data

            # our own progress bar counts entries; Ray Data's bars and plan banners would interleave
            # (its logging is configured when ray.data is imported, so quieten it after the import)
            for name in ("ray.data", "ray.data._internal.progress", "ray.data._internal.execution.streaming_executor"):
                logging.getLogger(name).setLevel(logging.ERROR)
            ctx = ray.data.DataContext.get_current()
            ctx.enable_progress_bars = False
            ctx.print_on_execution_start = False
            rows = [{"i": i, "item": pickle.dumps(it)} for i, it in enumerate(items)]
            ds = ray.data.from_items(rows, override_num_blocks=len(rows)).map_batches(
                _stream_udf, batch_size=1, batch_format="pyarrow", fn_kwargs={"fn": fn}, num_cpus=num_cpus
            )
            for batch in ds.iter_batches(batch_size=None, batch_format="pyarrow"):
                for i, node, done, payload in zip(*(batch.column(c).to_pylist() for c in ("i", "node", "done", "payload"))):
                    self.nodes_used.add(node)
                    if done:
                        progress.advance(task, 1)
                    else:
                        yield i, pickle.loads(payload)

    def _progress(self, desc: str, total: int):
        from contextlib import contextmanager

        @contextmanager
        def cm():
            progress = Progress(
                TextColumn("  {task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                disable=self.quiet or total == 0,
                transient=True,
            )
            with progress:
                task = progress.add_task(desc, total=total)
                yield progress, task

        return cm()
