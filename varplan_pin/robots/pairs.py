"""Which pairs of robot geometries are checked for collision, and why the others are not.

Every rule is decided on the *full* kinematic tree, the robot as described
before any joint is locked (:class:`LinkTree`); locking a joint only removes
it from the planned joints and never makes two links neighbours that were not.

Self pairs (two robot geometries) are skipped, with a reason, when:

* ``"adjacent on the full model"``: both geometries are on the same joint, or
  on a joint and its parent joint, of the full model (links joined by a
  joint touch there by design);
* ``"welded by locked joint X"``: they are on different joints connected only
  through locked joints, so they move rigidly together in the planned model.
  Their distance is the same in every configuration: checking them could only
  report a contact that no motion changes (a pair already in contact at the
  locked value would make every configuration collide), so they are skipped;
* ``"SRDF disable_collisions"``: the SRDF declares their links never to collide;
* ``"not in the user's GeometryModel"``: with ``pairs="model"``
  (:meth:`Robot.from_pinocchio <varplan_pin.robots.robot.Robot.from_pinocchio>`),
  the user's GeometryModel does not activate the pair;
* ``"payload touch link"``, ``"moves rigidly with the payload"``: a payload
  (:meth:`Robot.with_attached <varplan_pin.robots.robot.Robot.with_attached>`)
  and a link it may touch, or a link on the body that carries it.

A geometry's link is the name of its parent frame (Pinocchio's BODY frame of
the URDF link), not a part of the geometry's name.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pinocchio as pin

from varplan_pin.core.errors import InputError

ADJACENT = "adjacent on the full model"
SRDF = "SRDF disable_collisions"
NOT_IN_MODEL = "not in the user's GeometryModel"
PAYLOAD_TOUCH_LINK = "payload touch link"
RIGID_WITH_PAYLOAD = "moves rigidly with the payload"
OBSTACLE_TOUCH_LINK = "obstacle touch link"

#: The values of ``pairs=`` in :meth:`Robot.from_pinocchio
#: <varplan_pin.robots.robot.Robot.from_pinocchio>`.
PAIR_RULES = ("auto", "model", "all")

Pair = tuple[str, str]


def pair_key(a: str, b: str) -> Pair:
    """The unordered pair ``{a, b}`` as a sorted tuple (the key of every pair set)."""
    return (a, b) if a <= b else (b, a)


def welded_reason(joints: Iterable[str]) -> str:
    """The reason of a pair welded by the locked ``joints``."""
    joints = list(joints)
    return f"welded by locked joint{'s' if len(joints) > 1 else ''} {', '.join(joints)}"


@dataclass(frozen=True)
class LinkTree:
    """The full kinematic tree (before locking), on which the pair rules are decided.

    Attributes:
        joint_names: Joint names of the full model, ``[0]`` the universe.
        parents: Parent joint of each joint of the full model.
        locked: Indices of the locked joints.
        geometry_joint: Full-model parent joint of each collision geometry, by name.
        geometry_link: Link (parent frame name) of each collision geometry, by name.
    """

    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    locked: frozenset[int]
    geometry_joint: Mapping[str, int] = field(default_factory=dict)
    geometry_link: Mapping[str, str] = field(default_factory=dict)

    def body(self, joint: int) -> int:
        """The joint whose body ``joint``'s body is welded to: its nearest unlocked ancestor."""
        while joint in self.locked:
            joint = self.parents[joint]
        return joint

    def adjacent(self, ja: int, jb: int) -> bool:
        """Whether joints ``ja`` and ``jb`` are the same or parent and child."""
        return ja == jb or self.parents[ja] == jb or self.parents[jb] == ja

    def welding_joints(self, ja: int, jb: int) -> list[str]:
        """The locked joints between ``ja`` and ``jb`` if they move rigidly together, else []."""
        if ja == jb or self.body(ja) != self.body(jb):
            return []
        chain_a, chain_b = self._chain(ja), self._chain(jb)
        common = set(chain_a) & set(chain_b)
        between = [j for j in chain_a if j not in common] + [j for j in chain_b if j not in common]
        return [self.joint_names[j] for j in sorted(between)]

    def _chain(self, joint: int) -> list[int]:
        chain = [joint]
        while joint != 0:
            joint = self.parents[joint]
            chain.append(joint)
        return chain

    def with_geometry(self, name: str, joint: int, link: str) -> LinkTree:
        """This tree with one more geometry (a payload) on ``joint`` of the full model."""
        return LinkTree(
            self.joint_names,
            self.parents,
            self.locked,
            {**self.geometry_joint, name: joint},
            {**self.geometry_link, name: link},
        )


def link_tree(
    full: pin.Model, collision: pin.GeometryModel, locked: Iterable[int] = ()
) -> LinkTree:
    """The :class:`LinkTree` of the full model ``full`` and its geometry, before reduction."""
    joints, links = {}, {}
    for geom in collision.geometryObjects:
        joints[geom.name] = int(geom.parentJoint)
        links[geom.name] = geometry_link(full, geom)
    return LinkTree(
        tuple(full.names), tuple(int(p) for p in full.parents), frozenset(locked), joints, links
    )


def geometry_link(model: pin.Model, geom: pin.GeometryObject) -> str:
    """The link a geometry belongs to: the name of its parent frame.

    Pinocchio names URDF geometries ``<link>_<index>``, but a link name may
    itself end in ``_<digits>`` and a user's geometries may be named freely:
    the parent frame is the reliable answer. A geometry whose parent frame is
    not a BODY frame on its own joint (hand-built models) is its own link.
    """
    if 0 <= geom.parentFrame < model.nframes:
        frame = model.frames[geom.parentFrame]
        if frame.type == pin.FrameType.BODY and frame.parentJoint == geom.parentJoint:
            return frame.name
    return geom.name


def named_pairs(collision: pin.GeometryModel) -> set[Pair]:
    """The pairs a GeometryModel activates (its ``collisionPairs``), by geometry name."""
    names = [g.name for g in collision.geometryObjects]
    return {pair_key(names[p.first], names[p.second]) for p in collision.collisionPairs}


def srdf_link_pairs(path: Path) -> set[Pair]:
    """The link pairs an SRDF's ``disable_collisions`` elements declare never to collide."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"cannot read SRDF ({exc})", source=str(path)) from None
    return {
        pair_key(item.get("link1", ""), item.get("link2", ""))
        for item in root.iter("disable_collisions")
    }


def self_pair_reasons(
    tree: LinkTree,
    names: list[str],
    srdf_pairs: set[Pair] | None = None,
    model_pairs: set[Pair] | None = None,
) -> dict[Pair, str]:
    """The skipped self pairs of the geometries ``names``, each with its reason.

    Args:
        tree: The full kinematic tree and each geometry's joint and link.
        names: The robot's collision geometry names.
        srdf_pairs: Link pairs of the SRDF's ``disable_collisions``.
        model_pairs: The geometry pairs of the user's GeometryModel: only these
            are checked (``pairs="model"``), and adjacency is left to them;
            None applies the adjacency rule.

    Returns:
        ``{pair_key(a, b): reason}``; the first reason that applies, in the
        order of the module docstring.
    """
    srdf_pairs = srdf_pairs or set()
    joint, link = tree.geometry_joint, tree.geometry_link
    skipped = {}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            ja, jb = joint[a], joint[b]
            key = pair_key(a, b)
            welding = tree.welding_joints(ja, jb)
            if model_pairs is None and tree.adjacent(ja, jb):
                skipped[key] = ADJACENT
            elif welding:
                skipped[key] = welded_reason(welding)
            elif pair_key(link[a], link[b]) in srdf_pairs:
                skipped[key] = SRDF
            elif model_pairs is not None and key not in model_pairs:
                skipped[key] = NOT_IN_MODEL
    return skipped


@dataclass(frozen=True)
class CheckedPairs:
    """What a robot checks against itself.

    Attributes:
        checked: The geometry pairs checked, each sorted by name, in name order.
        skipped: Every other pair, with the reason it is not checked.
    """

    checked: tuple[Pair, ...]
    skipped: Mapping[Pair, str]

    def reasons(self) -> dict[str, int]:
        """How many pairs each reason skips."""
        counts: dict[str, int] = {}
        for reason in self.skipped.values():
            counts[reason] = counts.get(reason, 0) + 1
        return counts

    def __str__(self) -> str:
        lines = [f"{len(self.checked)} checked, {len(self.skipped)} skipped"]
        lines += [f"  checked  {a} / {b}" for a, b in self.checked]
        lines += [f"  skipped  {a} / {b}: {why}" for (a, b), why in sorted(self.skipped.items())]
        return "\n".join(lines)
