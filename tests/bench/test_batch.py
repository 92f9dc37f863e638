"""Many problems in parallel: thread and process pools, Dask (varplan_pin.bench.batch)."""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from varplan_pin.bench.batch import dask_executor, plan_many
from varplan_pin.bench.mbm import iter_problems
from varplan_pin.bench.records import RECORD_KEYS, run_problem
from varplan_pin.core.errors import InputError, SolverNotFound

PROBLEMS = list(iter_problems(per_family=2))  # 14 problems, two per family


def fake_run(problem, *, goal="pose", method="al", delays=None, fail=(), time_limit=1.0):
    """A cheap stand-in for run_problem: module level, hence picklable."""
    if (problem.family, problem.index) in fail:
        raise ValueError(f"boom in {problem.name}")
    time.sleep((delays or {}).get(problem.name, 0.0))
    return {
        "family": problem.family,
        "index": problem.index,
        "goal": goal,
        "method": method,
        "found": True,
        "verified": True,
        "pid": os.getpid(),
    }


def keys(records):
    return [(r["family"], r["index"]) for r in records]


def test_thread_pool_yields_in_input_order_even_when_later_ones_finish_first():
    # The first problems sleep longest, so they complete last.
    delays = {p.name: 0.02 * (len(PROBLEMS) - i) for i, p in enumerate(PROBLEMS)}
    with ThreadPoolExecutor(max_workers=len(PROBLEMS)) as pool:
        records = list(plan_many(PROBLEMS, pool, run=fake_run, delays=delays, goal="config"))
    assert keys(records) == [(p.family, p.index) for p in PROBLEMS]
    assert all(r["goal"] == "config" for r in records)  # kwargs reach run


def test_unordered_yields_every_problem_once():
    with ThreadPoolExecutor(max_workers=4) as pool:
        records = list(plan_many(PROBLEMS, pool, run=fake_run, ordered=False))
    assert sorted(keys(records)) == sorted((p.family, p.index) for p in PROBLEMS)


def test_an_exception_in_run_becomes_a_failure_record_and_the_batch_goes_on():
    bad = (PROBLEMS[3].family, PROBLEMS[3].index)
    with ThreadPoolExecutor(max_workers=2) as pool:
        records = list(
            plan_many(PROBLEMS, pool, run=fake_run, fail=(bad,), method="ompl", time_limit=2.0)
        )
    assert keys(records) == [(p.family, p.index) for p in PROBLEMS]
    failed = records[3]
    assert tuple(failed) == RECORD_KEYS
    assert failed["found"] is False and failed["verified"] is False
    assert failed["reason"].startswith(f"error: ValueError: boom in {PROBLEMS[3].name}")
    assert "test_batch.py:" in failed["reason"]  # where it was raised
    assert (failed["method"], failed["time_limit"]) == ("ompl", 2.0)
    assert failed["time_s"] is not None and failed["time_s"] >= 0
    assert all(r["verified"] for i, r in enumerate(records) if i != 3)


def test_default_process_pool_runs_in_other_processes():
    problems = PROBLEMS[:2]
    bad = (problems[1].family, problems[1].index)
    records = list(plan_many(problems, run=fake_run, workers=2, fail=(bad,)))
    assert keys(records) == [(p.family, p.index) for p in problems]
    assert records[0]["verified"] and records[0]["pid"] != os.getpid()
    assert records[1]["reason"].startswith("error: ValueError: boom")


def test_dask_local_cluster_runs_the_real_planner():
    pytest.importorskip("distributed")
    problems = [p for p in PROBLEMS if p.family == "table_pick"]
    with dask_executor("local", workers=2, processes=True) as dask:
        records = list(plan_many(problems, dask.executor, time_limit=1.0, goal="config"))
    assert keys(records) == [(p.family, p.index) for p in problems]
    for record in records:
        assert tuple(record) == RECORD_KEYS
        assert record["goal"] == "config" and record["method"] == "al"
        assert not record["reason"].startswith("error:"), record["reason"]
        assert record["time_s"] > 0


def test_dask_thread_workers_and_failure_records():
    pytest.importorskip("distributed")
    bad = (PROBLEMS[0].family, PROBLEMS[0].index)
    with dask_executor("local", workers=2, processes=False) as dask:
        records = list(plan_many(PROBLEMS[:3], dask.executor, run=fake_run, fail=(bad,)))
    assert keys(records) == [(p.family, p.index) for p in PROBLEMS[:3]]
    assert records[0]["reason"].startswith("error: ValueError") and records[1]["verified"]


def test_dask_missing_gives_the_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails
    with pytest.raises(SolverNotFound, match=r"pip install 'varplan_pin\[dask\]'"):
        dask_executor("local")


def test_unreachable_scheduler_is_an_input_error():
    pytest.importorskip("distributed")
    with pytest.raises(InputError, match="cannot connect"):
        dask_executor("tcp://127.0.0.1:1", timeout=1.0)


def test_run_problem_is_the_default_run():
    assert plan_many.__kwdefaults__["run"] is run_problem
