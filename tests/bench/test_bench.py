"""Benchmark records, summaries, Markdown tables and JSON lines (varplan_pin.bench)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from varplan_pin.bench import records as bench
from varplan_pin.bench.mbm import get_problem
from varplan_pin.bench.records import (
    RECORD_KEYS,
    format_summary,
    read_records,
    run_problem,
    summarize,
    write_records,
)
from varplan_pin.core.errors import InputError

# table_pick:1: the straight joint-space line from start to goal is collision-free;
# box:1: it is not (checked on the exact geometry).
FREE_LINE = ("table_pick", 1)
BLOCKED_LINE = ("box", 1)

TYPES = {
    "family": str,
    "index": int,
    "goal": str,
    "method": str,
    "planner": str,
    "seed": int,
    "time_limit": float,
    "found": bool,
    "verified": bool,
    "reason": str,
}
OPTIONAL_FLOATS = (
    "position_error",
    "orientation_error",
    "joint_error",
    "start_error",
    "time_s",
    "path_length",
    "l2_length",
)


def check_record(record: dict, family: str, index: int, goal: str, method: str) -> None:
    assert tuple(record) == RECORD_KEYS
    for key, kind in TYPES.items():
        assert isinstance(record[key], kind), key
    for key in OPTIONAL_FLOATS:
        assert record[key] is None or isinstance(record[key], float), key
    assert record["iterations"] is None or isinstance(record["iterations"], int)
    assert (record["family"], record["index"]) == (family, index)
    assert (record["goal"], record["method"]) == (goal, method)
    assert record["time_s"] > 0
    has_path = record["position_error"] is not None
    assert (record["joint_error"] is not None) == (goal == "config" and has_path)
    assert (record["path_length"] is not None) == has_path
    if record["verified"]:
        assert record["found"]
        for key in ("position_error", "orientation_error", "start_error"):
            assert record[key] < 1e-3, key
        if goal == "config":
            assert record["joint_error"] < 1e-3
        assert 0 < record["l2_length"] <= record["path_length"] + 1e-12
    json.dumps(record, allow_nan=False)  # strict JSON


# ------------------------------------------------------------------ run_problem
def test_run_problem_ours_gives_a_complete_honest_record():
    problem = get_problem(*FREE_LINE)
    record = run_problem(problem, goal="pose", method="al", time_limit=1.0)
    check_record(record, *FREE_LINE, "pose", "al")
    assert isinstance(record["iterations"], int)
    # Ours: found means verified (same check, recomputed end errors agree).
    assert record["verified"] == record["found"]
    assert record["time_s"] < 1.0 + 10.0  # budget + the planner's verification margin


def straight_line_peer(world, q_start, q_goal, *, time_limit=5.0, seed=0):
    waypoints = np.linspace(q_start, q_goal, 3)
    return SimpleNamespace(
        found=True, waypoints=waypoints, planning_time=0.0, reason="", planner="line"
    )


def failing_peer(world, q_start, q_goal, *, time_limit=5.0, seed=0):
    return SimpleNamespace(
        found=False,
        waypoints=np.zeros((0, 7)),
        planning_time=time_limit,
        reason="timeout",
        planner="line",
    )


@pytest.mark.parametrize("goal", ["config", "pose"])
def test_peer_polyline_is_verified_and_measured_exactly(monkeypatch, goal):
    monkeypatch.setattr(bench, "_get_peer", lambda name: straight_line_peer)
    problem = get_problem(*FREE_LINE)
    record = run_problem(problem, goal=goal, method="fake", time_limit=1.0)
    check_record(record, *FREE_LINE, goal, "fake")
    assert record["found"] and record["verified"], record["reason"]
    assert record["planner"] == "line"
    assert record["iterations"] is None
    dq = np.subtract(problem.goal, problem.start)
    assert record["path_length"] == pytest.approx(np.abs(dq).sum(), rel=1e-12)
    assert record["l2_length"] == pytest.approx(np.linalg.norm(dq), rel=1e-12)
    assert record["start_error"] == 0.0
    assert record["position_error"] < 1e-12 and record["orientation_error"] < 1e-6


def test_peer_colliding_polyline_is_found_but_not_verified(monkeypatch):
    monkeypatch.setattr(bench, "_get_peer", lambda name: straight_line_peer)
    record = run_problem(get_problem(*BLOCKED_LINE), goal="config", method="fake")
    check_record(record, *BLOCKED_LINE, "config", "fake")
    assert record["found"] and not record["verified"]
    assert record["reason"].startswith("collision at s=")
    assert record["path_length"] > 0  # lengths of unverified paths are still reported


def test_peer_failure_keeps_its_reason_and_has_no_path_values(monkeypatch):
    monkeypatch.setattr(bench, "_get_peer", lambda name: failing_peer)
    record = run_problem(get_problem(*FREE_LINE), goal="pose", method="fake", time_limit=0.5)
    check_record(record, *FREE_LINE, "pose", "fake")
    assert not record["found"] and not record["verified"]
    assert record["reason"] == "timeout"
    assert record["path_length"] is None and record["position_error"] is None


def test_run_problem_with_the_ompl_peer():
    peers = pytest.importorskip("varplan_pin.bench.peers")
    try:
        peers.get_peer("ompl")
    except Exception as exc:  # not installed
        pytest.skip(f"no OMPL peer: {exc}")
    record = run_problem(get_problem(*FREE_LINE), goal="config", method="ompl", time_limit=1.0)
    check_record(record, *FREE_LINE, "config", "ompl")
    assert record["iterations"] is None


def test_unknown_goal_mode_is_an_input_error():
    with pytest.raises(InputError, match="goal mode"):
        run_problem(get_problem(*FREE_LINE), goal="joint")


# ------------------------------------------------------------------ summaries
def synthetic_records() -> list[dict]:
    rng = np.random.default_rng(3)
    records = []
    for method in ("al", "ompl"):
        for family in ("box", "cage", "table_pick"):
            for index in range(1, 8):
                found = bool(rng.random() < 0.8)
                verified = found and bool(rng.random() < 0.9)
                records.append(
                    {
                        "family": family,
                        "index": index,
                        "goal": "pose",
                        "method": method,
                        "found": found,
                        "verified": verified,
                        "time_s": float(rng.exponential(2.0 if method == "al" else 1.0)),
                        "path_length": float(rng.uniform(1, 9)) if found else None,
                        "l2_length": float(rng.uniform(0.5, 4)) if found else None,
                    }
                )
    return records


def expected(records: list[dict]) -> dict:
    times = np.array([r["time_s"] for r in records])
    ok = [r for r in records if r["verified"]]
    lengths = np.array([r["path_length"] for r in ok])
    l2 = np.array([r["l2_length"] for r in ok])
    return {
        "n": len(records),
        "found_rate": np.mean([r["found"] for r in records]),
        "verified_rate": len(ok) / len(records),
        "time_median": np.median(times),
        "time_mean": np.mean(times),
        "time_p95": np.percentile(times, 95),
        "path_length_median": np.median(lengths),
        "path_length_mean": np.mean(lengths),
        "l2_length_median": np.median(l2),
        "l2_length_mean": np.mean(l2),
    }


def test_summarize_matches_numpy_per_family_and_overall():
    records = synthetic_records()
    summary = summarize(records)
    assert list(summary) == ["al", "ompl"]
    for method in ("al", "ompl"):
        table = summary[method]["pose"]
        assert list(table) == ["box", "cage", "table_pick", "all"]
        for family in ("box", "cage", "table_pick", "all"):
            group = [r for r in records if r["method"] == method and family in ("all", r["family"])]
            for key, value in expected(group).items():
                assert table[family][key] == pytest.approx(value, rel=1e-12), (family, key)
    json.dumps(summary, allow_nan=False)


def test_summarize_counts_failures_in_time_but_not_in_lengths():
    base = {"family": "box", "goal": "config", "method": "al"}
    records = [
        {**base, "index": 1, "found": True, "verified": True, "time_s": 1.0,
         "path_length": 2.0, "l2_length": 1.0},
        {**base, "index": 2, "found": False, "verified": False, "time_s": 9.0,
         "path_length": 50.0, "l2_length": 40.0},
        {**base, "index": 3, "found": False, "verified": False, "time_s": None,
         "path_length": None, "l2_length": None},
    ]  # fmt: skip
    s = summarize(records)["al"]["config"]["all"]
    assert s["n"] == 3 and s["found"] == 1 and s["verified"] == 1
    assert s["verified_rate"] == pytest.approx(1 / 3)
    assert s["time_median"] == pytest.approx(5.0)  # records without a time are left out
    assert s["path_length_median"] == 2.0 and s["l2_length_mean"] == 1.0
    none_verified = summarize(records[1:])["al"]["config"]["all"]
    assert none_verified["path_length_median"] is None and none_verified["verified_rate"] == 0


def test_format_summary_has_a_row_per_family_and_method_and_the_peer_comparison():
    records = synthetic_records()
    summary = summarize(records)
    text = format_summary(summary)
    lines = text.splitlines()
    assert lines[0] == "### goal: pose"
    header = [c.strip() for c in lines[2].split("|")[1:-1]]
    assert header[:3] == ["family", "method", "verified"]
    assert "L2 med [rad]" in header and "time p95 [s]" in header
    rows = {
        tuple(c.strip() for c in line.split("|")[1:3]): line
        for line in lines[4:]
        if line.startswith("|")
    }
    families = {"box", "cage", "table_pick", "**all**"}
    assert set(rows) == {(f, m) for f in families for m in ("al", "ompl")}
    all_al, all_ompl = summary["al"]["pose"]["all"], summary["ompl"]["pose"]["all"]
    assert f"({all_al['verified']}/{all_al['n']})" in rows[("**all**", "al")]
    assert f"{all_al['time_p95']:.3f}" in rows[("**all**", "al")]
    assert f"{all_ompl['l2_length_median']:.2f}" in rows[("**all**", "ompl")]
    speed = all_ompl["time_median"] / all_al["time_median"]
    comparison = [line for line in lines if line.startswith("al vs ompl")]
    assert len(comparison) == 1 and f"= {speed:.2f}x" in comparison[0]
    columns = [len(line.split("|")) for line in lines[2:] if line.startswith("|")]
    assert len(set(columns)) == 1  # a well-formed table


def test_format_summary_without_peer_has_no_comparison():
    records = [r for r in synthetic_records() if r["method"] == "al"]
    text = format_summary(summarize(records))
    assert " vs " not in text


# ------------------------------------------------------------------ JSON lines
def test_json_lines_round_trip_and_append(tmp_path):
    records = synthetic_records()[:5]
    records[0]["position_error"] = np.float64(1e-4)  # numpy scalars are written as numbers
    records[1]["time_s"] = float("nan")  # non-finite values become null
    path = tmp_path / "sub" / "bench.jsonl"
    written = write_records(path, (r for r in records[:3]))  # a generator is streamed
    assert len(written) == 3
    write_records(path, records[3:])
    back = read_records(path)
    assert len(back) == 5 and len(path.read_text().splitlines()) == 5
    assert back[0]["position_error"] == 1e-4 and back[1]["time_s"] is None
    assert back[2:] == records[2:]


def test_read_records_names_the_bad_line(tmp_path):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"a": 1}\n\n{"a": \n')
    with pytest.raises(InputError, match="bad.jsonl:3"):
        read_records(path)
    with pytest.raises(InputError, match="cannot read"):
        read_records(tmp_path / "missing.jsonl")


def test_several_backends_in_one_run_are_compared_with_the_first(tmp_path):
    import contextlib
    import io

    from varplan_pin.cli import main

    out, summary = tmp_path / "b.jsonl", tmp_path / "b.md"
    argv = ["bench", "mbm", "--families", "box", "--per-family", "1", "--workers", "1"]
    argv += ["--solver", "al,ipopt", "--out", str(out), "--summary", str(summary)]
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(argv) == 0
    methods = {json.loads(line)["method"] for line in out.read_text().splitlines()}
    assert methods == {"al", "ipopt"}
    page = summary.read_text()
    assert page.startswith("_Written by `") and "al vs ipopt: median time ipopt/al = " in page


def test_an_unknown_backend_in_the_list_stops_before_any_problem(tmp_path):
    from varplan_pin.cli import main

    out = tmp_path / "b.jsonl"
    argv = ["bench", "mbm", "--families", "box", "--per-family", "1", "--solver", "al,nope"]
    assert main([*argv, "--out", str(out)]) == 2
    assert not out.exists() or out.read_text() == ""
