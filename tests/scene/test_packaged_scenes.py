"""Packaged scene names: ``paper:`` for the paper's four scenes, ``scene:`` for the others."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from varplan_pin import data
from varplan_pin.cli import main
from varplan_pin.core.errors import InputError
from varplan_pin.scene import load_scene, packaged_scenes

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def test_the_paper_group_is_the_papers_four_scenes_in_its_order():
    assert list(data.paper_scenes()) == [
        "planar_three_obstacles",
        "staggered_cubes",
        "shelves",
        "bars",
    ]
    for name, path in data.paper_scenes().items():
        assert path == SCENES / f"{name}.yaml" and path.is_file()


def test_every_other_shipped_scene_is_in_the_other_group():
    shipped = {p.stem for p in SCENES.glob("*.yaml")}
    others = set(data.other_scenes())
    assert "carry_upright" in others
    assert not others & set(data.PAPER_SCENES)
    assert others | set(data.paper_scenes()) == shipped


def test_packaged_names_are_the_names_load_scene_takes():
    names = list(packaged_scenes())
    assert names[:4] == [f"paper:{n}" for n in data.PAPER_SCENES]
    assert names[4:] == [f"scene:{n}" for n in data.other_scenes()]
    for name, path in packaged_scenes().items():
        file_name = yaml.safe_load(path.read_text(encoding="utf-8"))["name"]
        assert load_scene(name).name == file_name == name.split(":", 1)[1]


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("paper:bars", "bars"),
        ("paper:planar", "planar_three_obstacles"),  # a unique prefix
        ("scene:carry_upright", "carry_upright"),
        ("scene:carry", "carry_upright"),
    ],
)
def test_each_prefix_loads_its_own_group(spec, expected):
    assert load_scene(spec).name == expected


@pytest.mark.parametrize(
    ("spec", "pointer"),
    [
        ("paper:carry_upright", "use scene:carry_upright"),
        ("paper:carry", "use scene:carry_upright"),
        ("scene:bars", "use paper:bars"),
        ("scene:shel", "use paper:shelves"),
    ],
)
def test_a_name_of_the_other_group_is_an_error_naming_its_own_prefix(spec, pointer):
    with pytest.raises(InputError, match=pointer):
        load_scene(spec)


def test_unknown_and_ambiguous_names_list_the_packaged_scenes():
    with pytest.raises(InputError, match=r"ambiguous \(paper:staggered_cubes, paper:shelves\)"):
        load_scene("paper:s")
    with pytest.raises(InputError, match="unknown packaged scene 'scene:nothing'") as error:
        load_scene("scene:nothing")
    assert all(name in str(error.value) for name in packaged_scenes())


def test_cli_plan_with_the_wrong_prefix_is_one_line_and_exit_2(capsys):
    assert main(["plan", "paper:carry_upright"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "use scene:carry_upright" in err


def test_varplan_scenes_lists_both_groups_under_their_prefixes(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    paper_part, _, other_part = out.partition("Other packaged scenes")
    assert "The paper's scenes" in paper_part
    for name in data.PAPER_SCENES:
        assert f"paper:{name} " in paper_part and f"paper:{name}" not in other_part
    for name in data.other_scenes():
        assert f"scene:{name} " in other_part and f"scene:{name}" not in paper_part
