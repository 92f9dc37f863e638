"""Run many benchmark problems in parallel: a process pool by default, or Dask.

:func:`plan_many` submits ``run(problem, **kwargs)`` for every problem to any
:class:`concurrent.futures.Executor` and yields one record per problem::

    from varplan_pin.bench.batch import dask_executor, plan_many
    from varplan_pin.bench.records import write_records
    from varplan_pin.bench.mbm import iter_problems

    problems = list(iter_problems(per_family=5))
    write_records("out/bench.jsonl", plan_many(problems, workers=4, time_limit=10.0))

    with dask_executor("local", workers=4) as dask:  # or "tcp://scheduler:8786"
        records = list(plan_many(problems, dask.executor, time_limit=10.0))

Only problems, ``run`` and ``kwargs`` cross process boundaries (pickled);
every worker builds the robot and collision geometry itself, once per process
(:func:`varplan_pin.bench.mbm.mbm_robot` is cached). On a remote Dask cluster the
workers need ``varplan_pin`` installed.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from varplan_pin.bench.records import failure_record, run_problem
from varplan_pin.core.errors import InputError, SolverNotFound

DASK_HINT = "pip install 'varplan_pin[dask]'"


BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def available_cpus() -> int:
    """CPUs this process may run on (the affinity mask where there is one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def process_pool(workers: int | None = None) -> cf.ProcessPoolExecutor:
    """A process pool of ``workers`` (default: :func:`available_cpus`) processes.

    Start method: ``forkserver`` where available (Linux, macOS), else
    ``spawn``; never ``fork``. Forking the caller would copy whatever threads
    it runs (a Dask client, pytest-xdist, BLAS pools) in an undefined state,
    and Python 3.12+ warns about it. The fork server preloads
    :mod:`varplan_pin.bench.preload` (Pinocchio, Coal, SciPy) once, so each worker
    starts quickly instead of re-importing them. As with ``spawn``,
    a script that calls this must guard its entry point with
    ``if __name__ == "__main__":``.

    Workers get one BLAS thread each (``OMP_NUM_THREADS`` and friends, unless
    set): the workers already fill the cores, and the planner's matrices are
    small.
    """
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["varplan_pin.bench.preload"])
    else:
        context = multiprocessing.get_context("spawn")
    return cf.ProcessPoolExecutor(max_workers=workers or available_cpus(), mp_context=context)


def _labels(kwargs: dict) -> dict:
    """The arguments of ``run`` that a failure record keeps."""
    return {k: v for k, v in kwargs.items() if k in ("goal", "method", "seed", "time_limit")}


def _guarded(run: Callable[..., dict], problem: Any, kwargs: dict) -> dict:
    """``run(problem, **kwargs)``; an exception becomes a failure record.

    Runs in the worker, so the exception (possibly unpicklable, e.g. from a
    C++ extension) never has to travel back; its time is kept.
    """
    t0 = time.perf_counter()
    try:
        return run(problem, **kwargs)
    except Exception as exc:
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        where = f"{os.path.basename(frame.filename)}:{frame.lineno}"
        reason = f"error: {type(exc).__name__}: {exc} (at {where})"
        return failure_record(problem, reason, time_s=time.perf_counter() - t0, **_labels(kwargs))


def _collect(future: cf.Future, problem: Any, kwargs: dict) -> dict:
    """The future's record, or a failure record if the execution itself failed."""
    try:
        return future.result()
    except Exception as exc:  # lost worker, pickling error, cancelled task, ...
        reason = f"error: {type(exc).__name__}: {exc}"
        return failure_record(problem, reason, **_labels(kwargs))


def plan_many(
    problems: Iterable[Any],
    executor: cf.Executor | None = None,
    *,
    run: Callable[..., dict] = run_problem,
    workers: int | None = None,
    ordered: bool = True,
    **kwargs: Any,
) -> Iterator[dict]:
    """Run ``run(problem, **kwargs)`` for every problem on ``executor``; yield the records.

    Args:
        problems: Problems (picklable; :class:`~varplan_pin.bench.mbm.MBMProblem` is).
        executor: Where to run; by default a :func:`process_pool` of
            ``workers`` processes, created here and shut down when the
            generator finishes or is closed.
        run: A picklable (module-level) function returning a record;
            :func:`varplan_pin.bench.records.run_problem` by default.
        workers: Size of the default pool (default :func:`available_cpus`,
            at most one per problem); ignored with ``executor``.
        ordered: Yield in input order (the default: JSON lines files are
            then reproducible and comparable line by line), or in completion
            order if False (smoother progress bars; the total time is the
            same).
        **kwargs: Passed to ``run`` (e.g. ``goal``, ``method``, ``seed``,
            ``time_limit``); picklable.

    Yields:
        One record per problem. A problem whose ``run`` raises yields a
        failure record (``found`` and ``verified`` False, ``reason``
        ``"error: Type: message (at file:line)"``) and the batch goes on; so
        does a problem whose execution failed (e.g. its worker process died:
        a dead process breaks a process pool, so every problem still pending
        in it then fails the same way, with ``time_s`` None).

    Nothing is submitted before the first record is asked for (this is a
    generator); then everything is submitted at once.
    """
    problems = list(problems)
    own = executor is None
    if own:
        executor = process_pool(min(workers or available_cpus(), max(1, len(problems))))
    futures: list[cf.Future] = []
    try:
        for problem in problems:
            try:
                futures.append(executor.submit(_guarded, run, problem, kwargs))
            except Exception as exc:  # e.g. an unpicklable problem on Dask
                failed: cf.Future = cf.Future()
                failed.set_exception(exc)
                futures.append(failed)
        position = {future: i for i, future in enumerate(futures)}
        for future in futures if ordered else cf.as_completed(futures):
            yield _collect(future, problems[position[future]], kwargs)
    finally:
        if own:
            executor.shutdown(wait=True, cancel_futures=True)
        else:
            for future in futures:
                future.cancel()


# ------------------------------------------------------------------ Dask
@dataclass
class DaskSession:
    """A Dask client and its executor (and the local cluster, if it made one).

    A context manager: leaving it (or :meth:`close`) closes the client and the
    local cluster.

    Attributes:
        executor: ``client.get_executor(pure=False)``, a
            :class:`concurrent.futures.Executor` for :func:`plan_many`
            (``pure=False``: identical submissions are still run separately).
        client: The ``distributed.Client``.
        cluster: The ``distributed.LocalCluster`` for ``"local"``, else None.
    """

    executor: cf.Executor
    client: Any
    cluster: Any = None

    def close(self) -> None:
        self.executor.shutdown(wait=False)
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self) -> DaskSession:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def dask_executor(
    address: str = "local",
    *,
    workers: int | None = None,
    processes: bool = True,
    timeout: float = 30.0,
    **cluster_kwargs: Any,
) -> DaskSession:
    """Connect to Dask: a new local cluster (``"local"``) or a scheduler's address.

    Args:
        address: ``"local"``, or a scheduler address such as ``"tcp://host:8786"``.
        workers: Workers of the local cluster (default :func:`available_cpus`),
            one thread each (the planner is CPU-bound Python: threads would
            share the GIL).
        processes: Local workers as processes (default) or threads of this
            process (no speed-up, but nothing to start: for tests).
        timeout: Seconds to wait for the scheduler [s].
        **cluster_kwargs: Passed to ``distributed.LocalCluster``.

    Returns:
        A :class:`DaskSession` (use it in a ``with`` block).

    Raises:
        SolverNotFound: ``distributed`` is not installed (with the install hint).
        InputError: The scheduler at ``address`` cannot be reached.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SolverNotFound(f"the Dask backend needs distributed ({DASK_HINT})") from None
    cluster = None
    if address == "local":
        settings: dict[str, Any] = {"dashboard_address": None}
        if processes:  # only this machine: no firewall prompt, works without a network
            settings["host"] = "127.0.0.1"
        settings.update(cluster_kwargs)
        cluster = LocalCluster(
            n_workers=workers or available_cpus(),
            threads_per_worker=1,
            processes=processes,
            **settings,
        )
        client = Client(cluster, timeout=timeout)
    else:
        try:
            client = Client(address, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(
                f"cannot connect to the Dask scheduler at {address!r} ({exc})", field="dask"
            ) from None
    return DaskSession(client.get_executor(pure=False), client, cluster)


__all__ = ["DaskSession", "available_cpus", "dask_executor", "plan_many", "process_pool"]
