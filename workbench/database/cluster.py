"""Where a build's partition tasks run: in this process, or on a Dask cluster.

``scheduler`` (of :func:`workbench.database.build_database` and ``workbench build
--scheduler``) is one of

* ``None`` -- the tasks run one after another in this process;
* ``"local"`` or ``"local:N"`` -- a :class:`distributed.LocalCluster` of ``N`` worker
  processes (default: the machine's cores) with one thread each, started for this build and
  closed after it;
* an address such as ``"tcp://10.0.0.5:8786"`` -- the scheduler of a running cluster
  (``dask scheduler`` / ``dask worker ADDRESS``); its workers must see the data folder and
  the database folder at the same paths as this process (a shared filesystem);
* a :class:`distributed.Client` -- used as it is and left open.

The same task function (:func:`.partition.build_partition`) runs in every case. The shared
context (manifest, feature registry, folders) goes to the workers once (as the result of
a task, so a worker that dies with it does not lose it);
each task returns only its partition's clips-table rows and counts. A task that fails --
an exception, or its worker dying (after Dask's own retries) -- is retried file by file, so
one file that crashes a worker is one skipped file with the reason, as in-process.
"""
from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from ..errors import DatabaseError
from .files import skip_reason
from .partition import PartitionContext, PartitionResult, PartitionSpec, build_partition, clips_frame

__all__ = ["describe_scheduler", "run_partitions"]

Scheduler = Any     # None | str | distributed.Client

_INSTALL_HINT = "Dask is not installed: pip install 'motion-workbench[scale]' (dask[distributed])"


def describe_scheduler(scheduler: Scheduler) -> str:
    """How a build report names where it ran: ``in-process``, ``local:N`` or the address."""
    if scheduler is None:
        return "in-process"
    if isinstance(scheduler, str):
        return scheduler
    return str(getattr(getattr(scheduler, "scheduler", None), "address", None) or scheduler)


def _local_workers(spec: str) -> int:
    _, _, count = spec.partition(":")
    if not count:
        return max(1, os.cpu_count() or 1)
    if not count.isdigit() or int(count) < 1:
        raise DatabaseError(f"--scheduler {spec!r}: expected local or local:N with N a positive number of workers")
    return int(count)


@contextmanager
def _client(scheduler: Scheduler) -> Iterator[Any]:
    """A ``distributed.Client`` for ``scheduler`` (not None); closes what it started."""
    try:
        import distributed
    except ImportError as exc:     # pragma: no cover - dask is in the scale extra
        raise DatabaseError(_INSTALL_HINT) from exc
    if isinstance(scheduler, distributed.Client):
        yield scheduler
        return
    if not isinstance(scheduler, str) or not scheduler:
        raise DatabaseError(f"scheduler: expected None, 'local[:N]', an address or a distributed.Client, "
                         f"got {scheduler!r}")
    if scheduler == "local" or scheduler.startswith("local:"):
        n = _local_workers(scheduler)
        with distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                      dashboard_address=None, silence_logs=logging.WARNING) as cluster, \
                distributed.Client(cluster) as client:
            yield client
        return
    try:
        client = distributed.Client(scheduler, timeout="30s")
    except OSError as exc:
        raise DatabaseError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({exc})") from exc
    with client:
        yield client


def _failed(spec: PartitionSpec, exc: BaseException) -> PartitionResult:
    """A single-file partition whose task failed: that file skipped with the reason."""
    reason = f"build task failed: {skip_reason(exc)}"
    return PartitionResult(spec, clips_frame([]), skipped=[{"file": rel, "reason": reason} for rel in spec.files])


def run_partitions(specs: list[PartitionSpec], context: PartitionContext, scheduler: Scheduler = None,
                   on_done: Callable[[PartitionResult], None] | None = None,
                   task: Callable[[PartitionSpec, PartitionContext], PartitionResult] = build_partition,
                   ) -> list[PartitionResult]:
    """Run ``task`` on every partition (in-process or on Dask, see the module), retrying a
    failed partition file by file; the results in clips-table order (``spec.order``).
    ``on_done`` is called in this process as each result arrives (progress)."""
    done = on_done or (lambda result: None)
    results: list[PartitionResult] = []
    if scheduler is None:
        for spec in specs:
            try:
                results.append(task(spec, context))
                done(results[-1])
            except Exception:
                for single in spec.singles():
                    try:
                        results.append(task(single, context))
                    except Exception as exc:   # this file fails its task: skip it, keep the rest
                        results.append(_failed(single, exc))
                    done(results[-1])
    else:
        with _client(scheduler) as client:
            results = _run_on_dask(client, specs, context, done, task)
    return sorted(results, key=lambda r: r.spec.order)


def _same(context: PartitionContext) -> PartitionContext:
    return context


def _run_on_dask(client: Any, specs: list[PartitionSpec], context: PartitionContext,
                 done: Callable[[PartitionResult], None],
                 task: Callable[[PartitionSpec, PartitionContext], PartitionResult]) -> list[PartitionResult]:
    from distributed import as_completed
    from distributed import wait as distributed_wait

    # The context as a task's result, not scattered data: if every worker holding it dies,
    # the scheduler computes it again instead of cancelling the tasks that need it.
    shared = client.submit(_same, context, pure=False)
    futures = client.map(task, specs, context=shared, pure=False)
    spec_of = dict(zip((f.key for f in futures), specs))
    pending = as_completed(futures)
    results: list[PartitionResult] = []
    suspects: list[PartitionSpec] = []
    for future in pending:
        spec = spec_of.pop(future.key)
        if future.status == "finished":
            results.append(future.result())
            done(results[-1])
        elif len(spec.files) > 1 or spec.order[1] == 0:
            retries = spec.singles()
            more = client.map(task, retries, context=shared, pure=False)
            spec_of.update(zip((f.key for f in more), retries))
            pending.update(more)
        else:
            # A worker that dies takes down the tasks queued on it too: only a task that also
            # fails when it runs alone on the cluster is the one to blame.
            suspects.append(spec)
        future.release()
    for spec in suspects:          # one at a time, nothing else running
        future = client.submit(task, spec, context=shared, pure=False)
        try:
            distributed_wait([future])
        except Exception:          # cancelled: reported below from the future
            pass
        if future.status == "finished":
            results.append(future.result())
        else:
            try:
                error = future.exception()
            except Exception as exc:    # cancelled (e.g. the scheduler lost it)
                error = exc
            results.append(_failed(spec, error))
        done(results[-1])
        future.release()
    return results
