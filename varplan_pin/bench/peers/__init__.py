"""Peer planners for benchmarks, registered by name behind guarded imports.

Each peer is a function ``plan(world, q_start, q_goal, *, time_limit, seed,
...) -> PeerPath`` planning between two joint configurations of a
:class:`~varplan_pin.geometry.world.CollisionWorld`. Peers whose package is not
installed are listed in :data:`install_hints`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

from varplan_pin.core.errors import SolverNotFound

peers: dict[str, Callable] = {}
install_hints: dict[str, str] = {}

try:
    from varplan_pin.bench.peers.ompl_ import PeerPath, plan_ompl
except ImportError:
    install_hints["ompl"] = install_hints["ompl_bp"] = "pip install 'varplan_pin[peers]'"
else:
    peers["ompl"] = plan_ompl
    # The same planner with the broad-phase validity check our seeds use.
    peers["ompl_bp"] = functools.partial(plan_ompl, broad_phase=True)

available_peers = sorted(peers)


def get_peer(name: str) -> Callable:
    """The peer planner registered as ``name``; raises :class:`SolverNotFound`."""
    if name in peers:
        return peers[name]
    if name in install_hints:
        raise SolverNotFound(
            f"peer planner {name!r} is not installed ({install_hints[name]}); "
            f"available: {available_peers}"
        )
    raise SolverNotFound(f"unknown peer planner {name!r}; available: {available_peers}")


__all__ = ["available_peers", "get_peer", "install_hints", "peers"]
if "ompl" in peers:
    __all__ += ["PeerPath", "plan_ompl"]
