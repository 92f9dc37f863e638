"""Robot: a Pinocchio model, its Coal collision geometry and a tool point.

All robots, whether from a URDF file, example-robot-data or a generated DH
chain, come through :meth:`Robot.from_urdf_string`, so they behave the same.
"""

from __future__ import annotations

import copy
import threading
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import as_finite_float, finite_array, read_text_file
from varplan_pin.core.meshes import coal_error_text
from varplan_pin.robots.collision_meshes import (
    MeshRecord,
    check_user_meshes,
    urdf_collision_model,
)
from varplan_pin.robots.pairs import (
    PAIR_RULES,
    PAYLOAD_TOUCH_LINK,
    RIGID_WITH_PAYLOAD,
    CheckedPairs,
    LinkTree,
    link_tree,
    named_pairs,
    pair_key,
    self_pair_reasons,
    srdf_link_pairs,
)

TOOL_FRAME_NAME = "varplan_tool"
# Visual meshes are for viewers (which read the files themselves): Pinocchio
# reads them with Coal's loader, each file once per process.
_VISUAL_MESH_LOADER = coal.CachedMeshLoader()
#: Most links (and most joints) a robot may have, and most collision
#: geometries. Checked on the URDF text before Pinocchio parses it:
#: Pinocchio's parser recurses once per link and crashes (a stack overflow,
#: not an exception) near 10,000 links, and the planner's self-collision
#: pairs grow with the square of the geometries: a chain of 200 links with
#: one geometry each peaks near 2 GB in a plan, one of 400 needs 9 GB to
#: build its collision world (docs/limits.md).
MAX_LINKS = 200
MAX_COLLISION_GEOMETRIES = 200


def _make_continuous_revolute(urdf_xml: str, source: str) -> str:
    """Check the URDF's size, and turn ``continuous`` joints into revolute
    ones limited to [-2 pi, 2 pi].

    The planner's decision vector is ``q in R^N`` (nq == nv); Pinocchio models
    continuous joints as unit complex numbers (nq = 2). Two turns either way
    covers every practical motion of such a joint.
    """
    if isinstance(urdf_xml, bytes):
        try:
            urdf_xml = urdf_xml.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InputError(
                f"URDF is not UTF-8 text (byte 0x{urdf_xml[exc.start]:02x} at offset {exc.start})",
                source=source,
            ) from None
    if not isinstance(urdf_xml, str):
        raise InputError(f"expected the URDF as text, got {type(urdf_xml).__name__}", source=source)
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise InputError(f"malformed URDF XML ({exc})", source=source) from None
    if root.tag != "robot":
        raise InputError(f"root element is <{root.tag}>, expected <robot>", source=source)
    for element, cap in (("link", MAX_LINKS), ("joint", MAX_LINKS)):
        count = sum(1 for _ in root.iter(element))
        if count > cap:
            raise InputError(
                f"the URDF has {count} <{element}> elements; at most {cap} are accepted",
                source=source,
            )
    count = sum(1 for link in root.iter("link") for _ in link.iter("collision"))
    if count > MAX_COLLISION_GEOMETRIES:
        raise InputError(
            f"the URDF has {count} <collision> elements; at most {MAX_COLLISION_GEOMETRIES} "
            "are accepted (the self-collision pairs grow with their square)",
            source=source,
        )
    changed = False
    for joint in root.iter("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
            limit.set("lower", str(-2 * np.pi))
            limit.set("upper", str(2 * np.pi))
            limit.set("effort", limit.get("effort", "100"))
            limit.set("velocity", limit.get("velocity", "3.14"))
            changed = True
    return ET.tostring(root, encoding="unicode") if changed else urdf_xml


@dataclass
class Robot:
    """A manipulator ready for planning.

    Attributes:
        name: Human-readable name.
        model: Pinocchio model with locked joints removed, ``nq == nv == N``.
        collision_model: Collision geometry of the links (meshes as BVH).
        visual_model: Visual geometry, for viewers (may equal the collision one).
        tool_frame: Name of the frame the tool point is attached to.
        tool_offset: Tool point in ``tool_frame`` [m].
        skipped_pairs: The self pairs of collision geometry names that are
            not checked, each with its reason (:mod:`varplan_pin.robots.pairs`;
            :attr:`checked_pairs` lists both sides).
        link_lengths: Length of each collision geometry [m], by name, used by
            the paper's normalised proximity measure.
        spec: The scene-file form of the robot (see :mod:`varplan_pin.robots.sources`),
            or None for a robot with no file form.
        link_tree: The full kinematic tree (before locking) and each
            geometry's joint and link there, which the pair rules are decided
            on; built from ``model`` if not given.
        pair_rule: ``"all"`` (the adjacency, welding and SRDF rules) or
            ``"model"`` (the self pairs of the user's GeometryModel).
        mesh_report: How each collision mesh was read: one
            :class:`~varplan_pin.robots.collision_meshes.MeshRecord` per mesh
            geometry (read from its file by the planner's reader, or a user's
            BVH verified against its file, replaced by the file's reading, or
            kept as given when it has no file).
    """

    name: str
    model: pin.Model
    collision_model: pin.GeometryModel
    visual_model: pin.GeometryModel
    tool_frame: str
    tool_offset: np.ndarray
    skipped_pairs: dict[tuple[str, str], str] = field(default_factory=dict)
    link_lengths: dict[str, float] = field(default_factory=dict)
    #: The scene-file form of this robot (``{"urdf": path, ...}``), if it has one.
    spec: dict | None = field(default=None, compare=False)
    link_tree: LinkTree | None = field(default=None, repr=False)
    pair_rule: str = "all"
    # Convex hulls of the collision meshes by geometry name, built on first
    # use (Qhull, which would otherwise run for every plan) and shared read-only.
    hull_cache: dict[str, object] = field(default_factory=dict, repr=False, compare=False)
    # The same shapes for the batched distance queries (varplan_pin.geometry.batch_distance).
    batch_shape_cache: dict = field(default_factory=dict, repr=False, compare=False)
    # The compiled kinematics of the model (varplan_pin.kinematics.kernel).
    kernel_cache: dict = field(default_factory=dict, repr=False, compare=False)
    # What the collision models derive from the robot's geometry alone (its
    # self pairs, spheres and levers; varplan_pin.geometry.collision_model).
    geometry_cache: dict = field(default_factory=dict, repr=False, compare=False)
    mesh_report: tuple[MeshRecord, ...] = field(default=(), repr=False, compare=False)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["hull_cache"] = {}  # a cache does not travel (rebuilt on first use)
        state["batch_shape_cache"] = {}
        state["kernel_cache"] = {}
        state["geometry_cache"] = {}
        state.pop("_planning_lock", None)  # a lock does not travel (made again on first use)
        return state

    @property
    def planning_lock(self) -> threading.RLock:
        """The lock every plan for this robot holds (:meth:`varplan_pin.planning.Planner.plan`).

        Plans share the robot's Pinocchio data, its compiled kernels and the
        caches above, none of which Coal or Pinocchio allow two threads to
        use at once: plans for one robot run one at a time, in any thread.
        """
        # dict.setdefault is atomic under the GIL: two threads get one lock.
        return self.__dict__.setdefault("_planning_lock", threading.RLock())

    def __post_init__(self) -> None:
        self.tool_offset = np.asarray(self.tool_offset, dtype=float).reshape(3)
        if self.link_tree is None:
            self.link_tree = link_tree(self.model, self.collision_model)
        if not self.model.existFrame(self.tool_frame):
            frames = [f.name for f in self.model.frames][1:]
            raise InputError(
                f"tool frame {self.tool_frame!r} does not exist; frames are {frames}",
                source=self.name,
                field="tool.frame",
            )
        parent = self.model.frames[self.model.getFrameId(self.tool_frame)]
        placement = parent.placement * pin.SE3(np.eye(3), self.tool_offset)
        if self.model.existFrame(TOOL_FRAME_NAME):
            raise InputError(f"frame name {TOOL_FRAME_NAME!r} is reserved", source=self.name)
        self.tool_frame_id = self.model.addFrame(
            pin.Frame(
                TOOL_FRAME_NAME,
                parent.parentJoint,
                self.model.getFrameId(self.tool_frame),
                placement,
                pin.FrameType.OP_FRAME,
            )
        )
        self.data = self.model.createData()

    # ------------------------------------------------------------------ pairs
    @property
    def disabled_pairs(self) -> frozenset[tuple[str, str]]:
        """The self pairs not checked (the keys of :attr:`skipped_pairs`), sorted name pairs."""
        return frozenset(self.skipped_pairs)

    @property
    def checked_pairs(self) -> CheckedPairs:
        """The self pairs checked, and every skipped one with its reason.

        Example::

            pairs = robot.checked_pairs
            len(pairs.checked), pairs.reasons()   # {"adjacent on the full model": 9, ...}
            print(pairs)                          # one line per pair
        """
        names = [g.name for g in self.collision_model.geometryObjects]
        checked = []
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                key = pair_key(a, b)
                if key not in self.skipped_pairs:
                    checked.append(key)
        return CheckedPairs(tuple(sorted(checked)), dict(self.skipped_pairs))

    @property
    def collision_links(self) -> tuple[str, ...]:
        """The links that carry collision geometry (payloads included), sorted.

        These are the names ``touch_links`` accept (:meth:`with_attached`,
        :class:`~varplan_pin.geometry.obstacles.Obstacle`).
        """
        return tuple(sorted(set(self.link_tree.geometry_link.values())))

    def geometry_link(self, geometry: str) -> str:
        """The link of the collision geometry named ``geometry`` (its own name if unknown)."""
        return self.link_tree.geometry_link.get(geometry, geometry)

    def unknown_links(self, links: Sequence[str]) -> list[str]:
        """The names in ``links`` that are not :attr:`collision_links`."""
        known = set(self.link_tree.geometry_link.values())
        return [link for link in links if link not in known]

    # ------------------------------------------------------- attached objects
    def with_attached(
        self,
        name: str,
        geometry: coal.CollisionGeometry,
        placement: pin.SE3,
        touch_links: Sequence[str] | None = None,
    ) -> Robot:
        """This robot carrying a payload fixed to the tool frame.

        The payload (a Coal shape, e.g. ``coal.Box``) is placed at
        ``placement`` in the tool frame (:attr:`tool_frame`, offset included)
        and collides like a link: with the obstacles and with every link but
        its touch links. The kinematics are shared; the collision model is a
        copy with the payload added.

        Args:
            name: The payload's geometry name (also its link name, for
                obstacles' ``touch_links``).
            geometry: Its shape.
            placement: Its placement in the tool frame.
            touch_links: The links the payload may touch (as MoveIt's attached
                objects' touch links). By default, the links on the joint that
                carries the tool frame and on the joints next to it in the full
                model (those hold it). Links that move rigidly with the payload
                (on the same body of the planned model) are never checked
                against it: no motion changes their distance.

        Raises:
            InputError: If a geometry of that name exists, or a touch link is
                not a link with collision geometry.
        """
        names = [g.name for g in self.collision_model.geometryObjects]
        if name in names:
            raise InputError(f"a collision geometry named {name!r} exists", field="attached")
        tree = self.link_tree
        frame = self.model.frames[self.tool_frame_id]
        # The joint of the full model whose body carries the tool frame (an unlocked one).
        body = tree.joint_names.index(self.model.names[frame.parentJoint])
        if touch_links is None:
            touching = {
                tree.geometry_link[g]
                for g in names
                if tree.adjacent(tree.geometry_joint[g], body)
                or tree.body(tree.geometry_joint[g]) == body
            }
        else:
            touch_links = [touch_links] if isinstance(touch_links, str) else list(touch_links)
            unknown = self.unknown_links(touch_links)
            if unknown:
                raise InputError(
                    f"touch_links {unknown} are not links with collision geometry; "
                    f"links: {list(self.collision_links)}",
                    source=self.name,
                    field="touch_links",
                )
            touching = set(touch_links)
        collision = self.collision_model.copy()
        payload = pin.GeometryObject(
            name, frame.parentJoint, self.tool_frame_id, frame.placement * placement, geometry
        )
        collision.addGeometryObject(payload)
        visual = self.visual_model.copy()
        shown = pin.GeometryObject(
            name, frame.parentJoint, self.tool_frame_id, frame.placement * placement, geometry
        )
        shown.meshColor = np.array([0.85, 0.55, 0.2, 1.0])
        visual.addGeometryObject(shown)
        skipped = dict(self.skipped_pairs)
        for other in names:
            if tree.geometry_link[other] in touching:
                skipped[pair_key(name, other)] = PAYLOAD_TOUCH_LINK
            elif tree.body(tree.geometry_joint[other]) == body:
                skipped[pair_key(name, other)] = RIGID_WITH_PAYLOAD
        carrying = copy.copy(self)
        carrying.name = f"{self.name}+{name}"
        carrying.collision_model = collision
        carrying.visual_model = visual
        carrying.skipped_pairs = skipped
        carrying.link_tree = tree.with_geometry(name, body, name)
        carrying.link_lengths = {**self.link_lengths, name: _geometry_extent(payload)}
        carrying.hull_cache = dict(self.hull_cache)
        carrying.batch_shape_cache = {}
        carrying.kernel_cache = {}
        carrying.geometry_cache = {}
        carrying.data = self.model.createData()
        return carrying

    # ----------------------------------------------------------------- loading
    @classmethod
    def from_urdf_string(
        cls,
        urdf_xml: str,
        *,
        name: str,
        tool_frame: str,
        tool_offset: np.ndarray | None = None,
        package_dirs: list[str] | None = None,
        srdf_path: str | Path | None = None,
        locked_joints: dict[str, float] | None = None,
        link_lengths: dict[str, float] | None = None,
        source: str | None = None,
    ) -> Robot:
        """Build a robot from URDF text.

        Args:
            urdf_xml: The URDF document.
            name: Robot name.
            tool_frame: Frame carrying the tool point (a link or joint name).
            tool_offset: Tool point in ``tool_frame`` [m]; zero by default.
            package_dirs: Folders against which ``package://`` URIs resolve.
            srdf_path: Optional SRDF whose ``disable_collisions`` are honoured.
            locked_joints: Joints removed from planning, by name, with the
                value [rad or m] they are locked at.
            link_lengths: Optional length per collision geometry [m].
            source: File name for error messages.

        Collision meshes are read by :func:`varplan_pin.core.meshes.read_mesh`
        (not by Coal's loader; see :attr:`mesh_report`).

        Raises:
            InputError: A URDF Pinocchio cannot read, or a collision mesh that
                cannot be found or read (naming the link and the mesh file).
        """
        source = source or name
        urdf_xml = _make_continuous_revolute(urdf_xml, source)
        locked_joints = _checked_locked_joints(locked_joints, source)
        tool_offset = _checked_tool_offset(tool_offset, source)
        try:
            full = pin.buildModelFromXML(urdf_xml)
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"Pinocchio cannot read this URDF ({exc})", source=source) from None
        dirs = [str(d) for d in (package_dirs or [])]
        # Collision meshes are read by the planner's reader (core.meshes), not Coal's.
        collision, meshes = urdf_collision_model(full, urdf_xml, dirs, source)
        try:
            visual = pin.buildGeomFromUrdfString(
                full, urdf_xml, pin.VISUAL, None, dirs, _VISUAL_MESH_LOADER
            )
        except (RuntimeError, ValueError, OSError) as exc:
            raise InputError(
                f"cannot load the URDF visual geometry ({coal_error_text(exc)})", source=source
            ) from None
        robot = cls._from_models(
            full,
            collision,
            visual,
            name=name,
            tool_frame=tool_frame,
            tool_offset=tool_offset,
            srdf_path=srdf_path,
            locked_joints=locked_joints,
            link_lengths=link_lengths,
            source=source,
        )
        robot.mesh_report = meshes
        return robot

    @classmethod
    def from_pinocchio(
        cls,
        model: pin.Model,
        collision_model: pin.GeometryModel,
        visual_model: pin.GeometryModel | None = None,
        *,
        tool_frame: str,
        tool_offset: np.ndarray | None = None,
        srdf: str | Path | None = None,
        locked_joints: dict[str, float] | None = None,
        name: str | None = None,
        urdf: str | Path | None = None,
        pairs: str = "auto",
    ) -> Robot:
        """A robot from the Pinocchio objects a user already has.

        The models are copied: the planner adds its tool frame to its own
        copy, never to ``model``.

        Every mesh BVH of ``collision_model`` whose ``meshPath`` is a file is
        compared with that file read by :func:`varplan_pin.core.meshes.read_mesh`
        (scaled by ``meshScale``); where they disagree (Coal's loader misreads
        some files), the robot uses the file's reading. A BVH with no file is
        used as given. :attr:`mesh_report` says which was which.

        Args:
            model: Kinematic model (e.g. from ``pin.buildModelsFromUrdf``).
            collision_model: Its collision geometry (meshes as Coal BVHs).
            visual_model: Its visual geometry, for viewers (the collision
                geometry by default).
            tool_frame: Frame carrying the tool point (a link or joint name).
            tool_offset: Tool point in ``tool_frame`` [m]; zero by default.
            srdf: Optional SRDF whose ``disable_collisions`` are honoured.
            locked_joints: Joints removed from planning, by name, with the
                value [rad or m] they are locked at.
            name: Robot name (the model's by default).
            urdf: The URDF file the models came from, if any: it gives the
                robot a file form, so that scenes with it can be written out
                (:meth:`varplan_pin.scene.Scene.to_yaml`).
            pairs: Which self pairs are checked. ``"model"``: exactly those
                ``collision_model.collisionPairs`` activates (what
                ``pin.computeCollisions`` would check), less the SRDF's and
                those welded by a locked joint. ``"all"``: the planner's rule,
                every pair but those adjacent on the full model, welded by a
                locked joint or disabled by the SRDF. ``"auto"`` (default):
                ``"model"`` if the GeometryModel activates any pair, else
                ``"all"`` (a model fresh from ``pin.buildModelsFromUrdf`` has
                none). :attr:`checked_pairs` shows the outcome.

        Raises:
            InputError: A joint with ``nq != nv`` (continuous or free-flyer;
                the URDF path plans continuous joints as revolute ones within
                [-2 pi, 2 pi]: use :meth:`from_urdf_file`, or lock the joint),
                a missing tool frame or locked joint, an unknown ``pairs``,
                ``pairs="model"`` with a GeometryModel that activates no pair,
                or a ``meshPath`` file that cannot be read as a mesh.
        """
        name = name or model.name or "robot"
        if model.njoints - 1 > MAX_LINKS or collision_model.ngeoms > MAX_COLLISION_GEOMETRIES:
            raise InputError(
                f"{model.njoints - 1} joints and {collision_model.ngeoms} collision geometries; "
                f"at most {MAX_LINKS} and {MAX_COLLISION_GEOMETRIES} are accepted",
                source=name,
                field="model",
            )
        locked_joints = _checked_locked_joints(locked_joints, name)
        tool_offset = _checked_tool_offset(tool_offset, name)
        if pairs not in PAIR_RULES:
            raise InputError(
                f"pairs must be one of {list(PAIR_RULES)}, got {pairs!r}",
                source=name,
                field="pairs",
            )
        model_pairs = named_pairs(collision_model)
        if pairs == "model" and not model_pairs:
            raise InputError(
                "pairs='model' but the GeometryModel activates no collision pair "
                "(call collision_model.addAllCollisionPairs() and pin.removeCollisionPairs, "
                "or use pairs='all')",
                source=name,
                field="pairs",
            )
        use_model = pairs == "model" or (pairs == "auto" and bool(model_pairs))
        for jid in range(1, model.njoints):
            joint = model.joints[jid]
            if joint.nq != joint.nv:
                raise InputError(
                    f"joint {model.names[jid]!r} has nq={joint.nq} != nv={joint.nv} "
                    "(continuous or free-flyer); build the robot with Robot.from_urdf_file, "
                    "which plans continuous joints as revolute ones within [-2 pi, 2 pi], "
                    "or lock the joint with locked_joints",
                    source=name,
                    field="model",
                )
        visual = (visual_model if visual_model is not None else collision_model).copy()
        collision = collision_model.copy()
        # Mesh BVHs with a file are checked against it (fixed if they disagree).
        meshes = check_user_meshes(collision, name)
        robot = cls._from_models(
            pin.Model(model),
            collision,
            visual,
            name=name,
            tool_frame=tool_frame,
            tool_offset=tool_offset,
            srdf_path=srdf,
            locked_joints=locked_joints,
            source=name,
            model_pairs=model_pairs if use_model else None,
        )
        if urdf is not None:
            robot.spec = urdf_spec(urdf, tool_frame, tool_offset, srdf, locked_joints)
        robot.mesh_report = meshes
        return robot

    @classmethod
    def _from_models(
        cls,
        full: pin.Model,
        collision: pin.GeometryModel,
        visual: pin.GeometryModel,
        *,
        name: str,
        tool_frame: str,
        tool_offset: np.ndarray | None,
        srdf_path: str | Path | None,
        locked_joints: dict[str, float] | None,
        link_lengths: dict[str, float] | None = None,
        source: str,
        model_pairs: set[tuple[str, str]] | None = None,
    ) -> Robot:
        """The robot of models the caller owns (they are reduced and changed).

        ``model_pairs``: the only self pairs to check (the user's GeometryModel's),
        or None for the adjacency rule; see :func:`~varplan_pin.robots.pairs.self_pair_reasons`.
        """
        names = [g.name for g in collision.geometryObjects]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise InputError(
                f"collision geometry names must be unique (pairs are named by them); "
                f"repeated: {duplicates}",
                source=source,
                field="collision_model",
            )
        locked = dict(locked_joints or {})
        q_ref = pin.neutral(full)
        lock_ids = []
        for joint_name, value in locked.items():
            if not full.existJointName(joint_name):
                raise InputError(
                    f"locked joint {joint_name!r} does not exist",
                    source=source,
                    field="locked_joints",
                )
            jid = full.getJointId(joint_name)
            q_ref[full.joints[jid].idx_q] = float(value)
            lock_ids.append(jid)
        # The pair rules are decided on the full model: locking a joint must not
        # make the links on either side of it neighbours.
        tree = link_tree(full, collision, lock_ids)
        if lock_ids:
            model, (collision, visual) = pin.buildReducedModel(
                full, [collision, visual], lock_ids, q_ref
            )
        else:
            model = full
        if model.nq != model.nv:
            raise InputError("every planned joint must have nq == nv", source=source)
        if model.nq == 0:
            raise InputError("the robot has no joint to plan", source=source)

        srdf_pairs = srdf_link_pairs(Path(srdf_path)) if srdf_path is not None else set()
        skipped = self_pair_reasons(tree, names, srdf_pairs, model_pairs)
        lengths = dict(link_lengths or {})
        for geom in collision.geometryObjects:
            lengths.setdefault(geom.name, _geometry_extent(geom))
        return cls(
            name=name,
            model=model,
            collision_model=collision,
            visual_model=visual,
            tool_frame=tool_frame,
            tool_offset=np.zeros(3) if tool_offset is None else tool_offset,
            skipped_pairs=skipped,
            link_lengths=lengths,
            link_tree=tree,
            pair_rule="all" if model_pairs is None else "model",
        )

    @classmethod
    def from_urdf_file(cls, path: str | Path, **kwargs) -> Robot:
        """Build a robot from a URDF file; see :meth:`from_urdf_string`."""
        path = Path(path)
        text = read_text_file(path, "URDF")
        kwargs.setdefault("name", path.stem)
        kwargs.setdefault("package_dirs", [str(path.parent), str(path.parent.parent)])
        robot = cls.from_urdf_string(text, source=str(path), **kwargs)
        robot.spec = urdf_spec(
            path,
            kwargs["tool_frame"],
            kwargs.get("tool_offset"),
            kwargs.get("srdf_path"),
            kwargs.get("locked_joints"),
            kwargs["package_dirs"],
        )
        return robot

    # -------------------------------------------------------------- kinematics
    @property
    def num_joints(self) -> int:
        return self.model.nq

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names)[1:]

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits [rad or m]."""
        return np.asarray(self.model.lowerPositionLimit, dtype=float).copy()

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits [rad or m]."""
        return np.asarray(self.model.upperPositionLimit, dtype=float).copy()

    @property
    def reach(self) -> float:
        """Length of the chain from the base to the tool point [m], at least 0.1 m.

        Sum of the distances between successive joint origins (and the tool
        point) at the neutral configuration: a scale for tolerances.
        """
        q = pin.neutral(self.model)
        pin.framesForwardKinematics(self.model, self.data, q)
        points = [self.data.oMi[j].translation for j in range(1, self.model.njoints)]
        points.append(self.data.oMf[self.tool_frame_id].translation)
        steps = [np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:], strict=True)]
        return max(0.1, float(sum(steps)))

    def tool_position(self, q: np.ndarray) -> np.ndarray:
        """World position of the tool point [m]."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.tool_frame_id].translation.copy()

    def tool_placement(self, q: np.ndarray) -> pin.SE3:
        """World placement of the tool frame."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.SE3(self.data.oMf[self.tool_frame_id])

    def tool_jacobian(self, q: np.ndarray) -> np.ndarray:
        """6 x N Jacobian of the tool frame, LOCAL_WORLD_ALIGNED (linear first)."""
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jac = pin.getFrameJacobian(
            self.model, self.data, self.tool_frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        # Pinocchio returns a 6 x 1 Jacobian as a vector of shape (6,).
        return np.array(jac).reshape(6, self.model.nv)

    def tool_positions(self, qs: np.ndarray) -> np.ndarray:
        """Tool positions [m] for configurations of shape (S, N)."""
        return np.array([self.tool_position(q) for q in np.atleast_2d(qs)])

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A uniform sample within the joint limits: ``rng.uniform(lower, upper)``,
        draw for draw, computed as Generator.uniform does at a fraction of its cost."""
        return self.random_configurations(rng, 1)[0]

    def random_configuration_near(
        self, q: np.ndarray, rng: np.random.Generator, spread: float = 0.1
    ) -> np.ndarray:
        """A Gaussian sample around ``q``, clipped to the joint limits.

        Args:
            spread: Standard deviation per joint, as a fraction of that
                joint's range (0.1: about 0.3-0.6 rad on a Panda).
        """
        return self.random_configurations_near(q, rng, 1, spread)[0]

    def random_configurations(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """``count`` draws of :meth:`random_configuration` at once, (count, N), draw for draw."""
        lo = self.lower
        return lo + (self.upper - lo) * rng.random((count, lo.size))

    def random_configurations_near(
        self, q: np.ndarray, rng: np.random.Generator, count: int, spread: float = 0.1
    ) -> np.ndarray:
        """``count`` draws of :meth:`random_configuration_near` at once, (count, N).

        Draw for draw: the same configurations as ``count`` calls.
        """
        lo, hi = self.lower, self.upper
        offset = spread * (hi - lo) * rng.standard_normal((count, lo.size))
        return np.minimum(np.maximum(np.asarray(q, dtype=float) + offset, lo), hi)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))


def _checked_locked_joints(locked: dict | None, source: str) -> dict[str, float]:
    """``locked`` as ``{joint name: finite value}``; an InputError naming the joint otherwise."""
    if locked is None:
        return {}
    if not isinstance(locked, dict):
        raise InputError(
            f"expected a mapping of joint names to values, got {type(locked).__name__}",
            source,
            "locked_joints",
        )
    out = {}
    for joint, value in locked.items():
        number = as_finite_float(value)
        if not isinstance(joint, str) or number is None:
            raise InputError(
                f"expected a finite value [rad or m], got {value!r:.40}",
                source,
                f"locked_joints.{joint}",
            )
        out[joint] = number
    return out


def _checked_tool_offset(offset, source: str) -> np.ndarray | None:
    """``offset`` as 3 finite numbers [m] (None stays None)."""
    if offset is None:
        return None
    return finite_array(offset, source, "tool.offset", (3,))


def urdf_spec(
    urdf: str | Path,
    tool_frame: str,
    tool_offset: np.ndarray | None = None,
    srdf: str | Path | None = None,
    locked_joints: dict[str, float] | None = None,
    package_dirs: list[str] | None = None,
) -> dict:
    """The scene-file form ``{"urdf": ..., "tool": ...}`` of a URDF robot (absolute paths)."""
    spec: dict = {"urdf": str(Path(urdf).resolve())}
    if srdf is not None:
        spec["srdf"] = str(Path(srdf).resolve())
    if package_dirs:
        spec["package_dirs"] = [str(Path(d).resolve()) for d in package_dirs]
    if locked_joints:
        spec["locked_joints"] = {str(k): float(v) for k, v in locked_joints.items()}
    tool: dict = {"frame": tool_frame}
    if tool_offset is not None:
        tool["offset"] = [float(v) for v in np.asarray(tool_offset, dtype=float).reshape(3)]
    spec["tool"] = tool
    return spec


def _geometry_extent(geom: pin.GeometryObject) -> float:
    """Largest side of the geometry's local bounding box [m]."""
    shape = geom.geometry
    shape.computeLocalAABB()
    aabb = shape.aabb_local
    return float(np.max(np.asarray(aabb.max_) - np.asarray(aabb.min_)))
