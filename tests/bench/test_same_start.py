"""varplan compare --same-start: NLP solvers on the same program from the same start."""

from __future__ import annotations

import contextlib
import io
import json

from varplan_pin.bench import same_start
from varplan_pin.cli import main
from varplan_pin.scene import load_scene


def test_every_backend_starts_from_the_same_guess():
    scene = load_scene("paper:planar_three_obstacles")
    assert same_start.start_of(scene, 0).tobytes() == same_start.start_of(scene, 0).tobytes()
    rows = same_start.run(["paper:planar_three_obstacles"], seeds=1, backends=["al", "ipopt"])
    assert [r.backend for r in rows] == ["al", "ipopt"]
    al = rows[0]
    assert al.found and al.reason == "" and al.evaluations > 0 and al.objective > 0
    for row in rows:
        assert row.found == (row.reason == "")


def test_the_cli_writes_the_solver_table(tmp_path):
    argv = ["compare", "paper:planar_three_obstacles", "--seeds", "1", "--same-start"]
    argv += ["--solvers", "al", "--out", str(tmp_path)]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        assert main(argv) == 0
    assert "planar_three_obstacles al seed 0: found True" in err.getvalue()
    rows = json.loads((tmp_path / "same_start.json").read_text())
    assert rows[0]["backend"] == "al" and rows[0]["found"]
    page = (tmp_path / "same_start.md").read_text()
    assert page.startswith("_Written by `") and "| planar_three_obstacles | al | 1/1 |" in page
