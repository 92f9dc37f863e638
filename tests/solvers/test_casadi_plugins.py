"""CasADi's other nlpsol plugins, selectable by name through the same NLP."""

from __future__ import annotations

import pytest

from varplan_pin import InputError, SolverNotFound, load_scene, plan
from varplan_pin.solvers import (
    CASADI_PLUGINS,
    available_backends,
    get_backend,
    unavailable_backends,
)


def test_the_registry_lists_present_and_unusable_plugins():
    present = available_backends()
    assert {f"casadi:{p}" for p in CASADI_PLUGINS} <= set(present)
    missing = unavailable_backends()
    for licensed in ("knitro", "snopt", "worhp", "conopt", "ampl"):
        assert f"casadi:{licensed}" in missing
    with pytest.raises(SolverNotFound, match=r"licence.*available: \['al'"):
        get_backend("casadi:snopt")
    with pytest.raises(SolverNotFound, match="unknown solver 'casadi:nope'"):
        get_backend("casadi:nope")


@pytest.mark.parametrize("solver", ["casadi:bonmin", "casadi:feasiblesqpmethod"])
def test_a_plugin_plans_the_planar_scene(solver):
    result = plan(load_scene("paper:planar_three_obstacles"), solver=solver, seed=0)
    assert result.found, result.reason
    assert result.solver == solver


def test_plugin_options_pass_through_and_are_checked():
    scene = load_scene("paper:planar_three_obstacles")
    with pytest.raises(InputError, match="refused the options"):
        plan(scene, solver="casadi:bonmin", solver_options={"plugin_options": {"nope": 1}})
    with pytest.raises(InputError, match="did you mean 'plugin_options'"):
        plan(scene, solver="casadi:bonmin", solver_options={"plugin_option": {}})
