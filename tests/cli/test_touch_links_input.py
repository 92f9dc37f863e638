"""``touch_links`` in scene files: a name that is not a link with collision geometry, or a
value that is not a list of names, exits 2 in one line naming file, field and value."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest
import yaml

from varplan_pin.cli import main

ROOT = Path(__file__).resolve().parents[2]
PLANAR = ROOT / "scenes" / "planar_three_obstacles.yaml"


def run(*argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue()


@pytest.mark.parametrize(
    ("change", "fragments"),
    [
        (
            lambda d: d["obstacles"][1].update(touch_links=["link9"]),
            ["obstacles[1].touch_links", "['link9']", "link8"],
        ),
        (
            lambda d: d["obstacles"][0].update(touch_links="link1"),
            ["obstacles[0].touch_links", "expected a list of link names", "'link1'"],
        ),
        (
            lambda d: d.update(
                attached=[{"name": "pad", "type": "sphere", "radius": 0.1, "touch_links": ["x"]}]
            ),
            ["attached[0].touch_links", "['x']"],
        ),
        (
            lambda d: d["obstacles"][2].update(touch_links=["link1", 7]),
            ["obstacles[2].touch_links", "['link1', 7]"],
        ),
    ],
)
def test_bad_touch_links_exit_2_in_one_line(tmp_path, change, fragments):
    data = yaml.safe_load(PLANAR.read_text())
    data["robot"]["dh"] = str(ROOT / "robots" / "planar8.yaml")
    change(data)
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "result.json"
    code, err = run("plan", str(path), "--out", str(out))
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for fragment in [str(path), *fragments]:
        assert fragment in lines[0], lines[0]
    assert not out.exists()
