"""Meshcat views of a planned motion: a self-contained HTML page or a live viewer.

The plan is drawn as in the paper's figures: the robot (its visual meshes, or
the box links of a DH robot) moving along the path, the obstacles in red, the
end-effector trace as a thin tube, the control configurations as
semi-transparent ghosts and frames at the end targets. The motion is a
meshcat animation (play / pause / scrub under "Animations" in the page's
controls).

:func:`write_html` needs no server: it records the meshcat commands in memory
and exports them as meshcat's own server does for ``Visualizer.static_html()``
(the viewer's JavaScript and every mesh are embedded, so the page opens
offline). :func:`show` starts meshcat's server on localhost. meshcat is
imported only inside these functions.

Pages stay small and open fast: every display mesh is simplified
(:mod:`varplan_pin.viz.display_mesh`; the planner's collision geometry is
never touched), stored once as packed binary arrays, and the moving robot and
every ghost are one three.js object that refers to those meshes by uuid.
"""

from __future__ import annotations

import contextlib
import functools
import sys
import uuid
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from varplan_pin.core.files import write_text
from varplan_pin.viz.common import (
    Shown,
    check_result,
    default_view,
    is_planar,
    shown,
    skeleton,
    surface_points,
)
from varplan_pin.viz.display_mesh import (
    DISPLAY_FACES,
    GHOST_FACES,
    MeshPart,
    geometry_object_parts,
    shape_parts,
)

OBSTACLE_COLOR = (0.85, 0.12, 0.12, 1.0)
ROBOT_COLOR = (0.15, 0.35, 0.85, 1.0)  # links of robots made of primitives (DH robots)
GHOST_COLOR = (0.15, 0.35, 0.85, 0.22)
TRACE_COLOR = 0x108020
#: The meshcat path of the robot and its ghosts (one three.js object).
ROBOT_PATH = "robot"
# The page's uuids are derived from names, so that the same plan gives the same page.
_UUIDS = uuid.UUID("5d1f0c4e-8f1e-4f7a-9a57-3c2b8d6e1a01")
# msgpack extension codes of typed arrays, as meshcat's viewer decodes them.
_TYPED_ARRAYS = {
    np.dtype(np.int8): ("Int8Array", 0x11),
    np.dtype(np.uint16): ("Uint16Array", 0x14),
    np.dtype(np.uint32): ("Uint32Array", 0x16),
    np.dtype(np.float32): ("Float32Array", 0x17),
}


def _meshcat():
    """meshcat, imported without its warning about pyzmq's deprecated ioloop."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.servers.zmqserver  # noqa: F401
    return meshcat


def _uuid(name: str) -> str:
    return str(uuid.uuid5(_UUIDS, name))


# ------------------------------------------------------------ three.js JSON
def _typed_array(values: np.ndarray, item_size: int, normalized: bool = False) -> dict:
    import umsgpack

    values = np.ascontiguousarray(values)
    name, code = _TYPED_ARRAYS[values.dtype]
    return {
        "itemSize": item_size,
        "type": name,
        "array": umsgpack.Ext(code, values.astype(values.dtype.newbyteorder("<")).tobytes()),
        "normalized": normalized,
    }


def _buffer_geometry(part: MeshPart, geometry_uuid: str) -> dict:
    """A three.js BufferGeometry of a display mesh part: packed binary arrays.

    Normals are stored as normalised bytes (the viewer scales them back to
    [-1, 1]); indices as 16-bit integers when the vertices allow.
    """
    index_type = np.uint16 if len(part.vertices) <= np.iinfo(np.uint16).max else np.uint32
    normals = np.clip(np.round(part.normals * 127.0), -127, 127).astype(np.int8)
    return {
        "uuid": geometry_uuid,
        "type": "BufferGeometry",
        "data": {
            "attributes": {
                "position": _typed_array(part.vertices.astype(np.float32), 3),
                "normal": _typed_array(normals, 3, normalized=True),
            },
            "index": _typed_array(part.faces.astype(index_type).reshape(-1), 1),
        },
    }


def _hex(rgba) -> int:
    return int(rgba[0] * 255) * 65536 + int(rgba[1] * 255) * 256 + int(rgba[2] * 255)


def _material(rgba, material_uuid: str, *, ghost: bool = False) -> dict:
    """A three.js material of colour ``rgba`` (transparent when its alpha is below 1).

    Solid parts are lit per pixel on both sides (mesh files do not all agree
    on their winding). Ghosts are lit per vertex on their front sides only:
    a transparent double-sided material is drawn twice, and software
    renderers (a headless browser) spend most of a frame on the dozen
    overlapping ghosts.
    """
    opacity = float(rgba[3])
    material = {
        "uuid": material_uuid,
        "type": "MeshLambertMaterial" if ghost else "MeshPhongMaterial",
        "color": _hex(rgba),
        "side": 0 if ghost else 2,
        "transparent": opacity < 1.0,
        "opacity": opacity,
    }
    if ghost:
        material["depthWrite"] = False  # overlapping ghosts stay seen through each other
    else:
        material["shininess"] = 30
    return material


def _matrix(placement: pin.SE3) -> list[float]:
    """A placement as three.js wants a matrix: 16 numbers, column by column."""
    return [float(x) for x in placement.homogeneous.flatten(order="F")]


class _SceneObject:
    """A ready three.js scene JSON for ``Visualizer.set_object`` (meshcat's ``Object`` API)."""

    def __init__(self, data: dict):
        self.data = data

    def lower(self) -> dict:
        return self.data


@functools.cache
def _scene_object_class() -> type:
    mg = _meshcat().geometry
    # meshcat's SetObject takes an Object as it is, and only calls its lower().
    return type("SceneObject", (_SceneObject, mg.Object), {})


def _scene_object(data: dict):
    return _scene_object_class()(data)


class _Command:
    """A meshcat command already lowered (``window.send`` calls ``lower()``)."""

    def __init__(self, data: dict):
        self.data = data

    def lower(self) -> dict:
        return self.data


# ------------------------------------------------------------------- robot
class _RobotDrawing:
    """The robot's display meshes, materials and the three.js object of arm and ghosts."""

    def __init__(self, robot, max_faces: int, ghost_faces: int | None):
        self.robot = robot
        self.model = robot.visual_model
        self.data = self.model.createData()
        self.geometries: dict[str, dict] = {}  # by part key: stored once
        self.materials: dict[str, dict] = {}
        self.ghost_material = self._material(GHOST_COLOR, ghost=True)
        # Geometry fixed to the world (locked joints, a robot's base) is neither
        # animated nor ghosted: it would only be drawn over itself.
        self.moving = [i for i, g in enumerate(self.model.geometryObjects) if g.parentJoint > 0]
        # Per geometry object, [(geometry uuid, material uuid), ...] of the arm
        # and of the ghosts (coarser meshes: they are seen through, a dozen times).
        self.links, self.ghost_links = [], []
        primitives = _all_primitives(self.model)
        for i, geometry_object in enumerate(self.model.geometryObjects):
            meshes = []
            for part in geometry_object_parts(geometry_object, max_faces):
                color = _link_color(geometry_object, part, primitives)
                meshes.append((self._geometry(part), self._material(color)))
            self.links.append(meshes)
            ghosted = ghost_faces is not None and i in self.moving
            parts = geometry_object_parts(geometry_object, ghost_faces) if ghosted else ()
            self.ghost_links.append([(self._geometry(p), self.ghost_material) for p in parts])

    def _geometry(self, part: MeshPart) -> str:
        if part.key not in self.geometries:
            self.geometries[part.key] = _buffer_geometry(part, _uuid(f"geometry/{part.key}"))
        return self.geometries[part.key]["uuid"]

    def _material(self, rgba, ghost: bool = False) -> str:
        name = f"{'ghost' if ghost else 'solid'}/{tuple(round(float(c), 4) for c in rgba)}"
        if name not in self.materials:
            self.materials[name] = _material(rgba, _uuid(f"material/{name}"), ghost=ghost)
        return self.materials[name]["uuid"]

    def placements(self, q: np.ndarray) -> list[pin.SE3]:
        pin.forwardKinematics(self.robot.model, self.robot.data, np.asarray(q, dtype=float))
        pin.updateGeometryPlacements(self.robot.model, self.robot.data, self.model, self.data)
        return [pin.SE3(m) for m in self.data.oMg]

    def link_uuid(self, i: int) -> str:
        return _uuid(f"arm/{i}/{self.model.geometryObjects[i].name}")

    def scene_json(self, q: np.ndarray, ghosts: np.ndarray) -> dict:
        """The three.js object: the arm at ``q`` and a ghost at each of ``ghosts``."""
        names = [g.name for g in self.model.geometryObjects]
        arm = []
        for i, (placement, meshes) in enumerate(zip(self.placements(q), self.links, strict=True)):
            arm.append(
                _group(
                    self.link_uuid(i),
                    names[i],
                    [
                        _mesh(f"arm/{i}/{k}", f"{names[i]}_{k}", g, m)
                        for k, (g, m) in enumerate(meshes)
                    ],
                    placement,
                )
            )
        drawn_ghosts = []
        for j, qj in enumerate(ghosts):
            meshes = []
            placements = self.placements(qj)
            for i in self.moving:
                for k, (g, m) in enumerate(self.ghost_links[i]):
                    label = f"ghost/{j}/{i}/{k}"
                    meshes.append(_mesh(label, f"{names[i]}_{k}", g, m, placements[i]))
            drawn_ghosts.append(_group(_uuid(f"ghost/{j}"), f"p{j:02d}", meshes))
        root = _group(
            _uuid("robot"),
            "robot",
            [_group(_uuid("arm"), "arm", arm), _group(_uuid("ghosts"), "ghosts", drawn_ghosts)],
        )
        return {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": list(self.geometries.values()),
            "materials": list(self.materials.values()),
            "object": root,
        }

    def animation(self, qs: np.ndarray, fps: int, play: bool, repetitions: int, path: str) -> dict:
        """A ``set_animation`` command moving the arm's links through ``qs``.

        Each track names its link by uuid: three.js finds it under the animated
        root (the whole robot object at ``path``).
        """
        import meshcat.animation as ma

        positions = {i: [] for i in self.moving}
        rotations = {i: [] for i in self.moving}
        for q in qs:
            placements = self.placements(q)
            for i in self.moving:
                matrix = placements[i].homogeneous
                positions[i].append(ma.js_position(matrix))
                rotations[i].append(ma.js_quaternion(matrix))
        tracks = []
        for i in self.moving:
            for prop, jstype, values in (
                ("position", "vector3", positions[i]),
                ("quaternion", "quaternion", rotations[i]),
            ):
                keys = [{"time": f, "value": [float(x) for x in v]} for f, v in enumerate(values)]
                tracks.append({"name": f"{self.link_uuid(i)}.{prop}", "type": jstype, "keys": keys})
        return {
            "type": "set_animation",
            "path": "",
            "animations": [
                {
                    "path": f"{path}/<object>",
                    "clip": {"fps": fps, "name": "default", "tracks": tracks},
                }
            ],
            "options": {"play": play, "repetitions": repetitions},
        }


def _group(group_uuid: str, name: str, children: list, placement: pin.SE3 | None = None) -> dict:
    group = {"uuid": group_uuid, "type": "Group", "name": name, "children": children}
    if placement is not None:
        group["matrix"] = _matrix(placement)
    return group


def _mesh(label: str, name: str, geometry: str, material: str, placement=None) -> dict:
    mesh = {
        "uuid": _uuid(label),
        "type": "Mesh",
        "name": name,
        "geometry": geometry,
        "material": material,
    }
    if placement is not None:
        mesh["matrix"] = _matrix(placement)
    return mesh


def _all_primitives(geometry_model: pin.GeometryModel) -> bool:
    import coal

    return all(isinstance(g.geometry, coal.ShapeBase) for g in geometry_model.geometryObjects)


def _link_color(geometry_object: pin.GeometryObject, part: MeshPart, primitives: bool):
    """A link's colour as a viewer of the URDF shows it.

    The robot colour for a robot of primitives; the URDF's material when it
    gives one (it overrides the mesh file's, as in Pinocchio's viewer);
    else the mesh file's colour; else Pinocchio's default.
    """
    if primitives:
        return ROBOT_COLOR
    if geometry_object.overrideMaterial or part.color is None:
        return tuple(float(c) for c in geometry_object.meshColor)
    return part.color


# --------------------------------------------------------------- obstacles
def _obstacle_json(obstacle, max_faces: int) -> dict | None:
    parts = shape_parts(obstacle.geometry(), max_faces)
    if not parts:
        return None
    name = f"obstacle/{obstacle.name}"
    material = _material(OBSTACLE_COLOR, _uuid(f"{name}/material"))
    geometries = [_buffer_geometry(p, _uuid(f"{name}/{k}")) for k, p in enumerate(parts)]
    meshes = [
        _mesh(f"{name}/mesh/{k}", f"{obstacle.name}_{k}", g["uuid"], material["uuid"])
        for k, g in enumerate(geometries)
    ]
    return {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": geometries,
        "materials": [material],
        "object": _group(_uuid(name), obstacle.name, meshes, obstacle.placement),
    }


def _bounds(what: Shown, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box around ``points`` and the obstacles [m]."""
    allp = np.vstack([points] + [surface_points(o, 8) for o in what.obstacles])
    return allp.min(axis=0), allp.max(axis=0)


# -------------------------------------------------------------------- draw
def draw(
    vis,
    scene,
    result,
    *,
    fps: int = 30,
    duration: float = 5.0,
    ghosts: bool = True,
    loop: bool = True,
    view: tuple[float, float, float] | None = None,
    max_faces: int = DISPLAY_FACES,
    ghost_faces: int = GHOST_FACES,
) -> dict:
    """Draw a plan into a meshcat ``Visualizer``.

    Args:
        vis: A ``meshcat.Visualizer`` (live, or the in-memory one of :func:`write_html`).
        scene: What the result was planned in: a Scene, a Planner, a Robot,
            or a :class:`~varplan_pin.viz.common.Shown`.
        result: A found :class:`~varplan_pin.planning.result.Result`.
        fps: Animation frame rate.
        duration: Animation length [s]; the path is resampled uniformly in ``s``.
        ghosts: Draw the control configurations as semi-transparent ghosts.
        loop: Repeat the animation (else it plays once and stops at the goal).
        view: Camera direction from the scene centre (world frame); by default
            from above for planar scenes, oblique otherwise.
        max_faces: Most triangles of each link's or obstacle's display mesh
            (display only: the planner's geometry is never simplified).
        ghost_faces: Most triangles of each link of a ghost.

    Returns:
        What was drawn: ``frames`` (configurations animated), ``trace`` (tool
        positions, (F, 3)), ``ghosts`` (control configurations drawn),
        ``bounds`` (scene box), ``planar``.

    Raises:
        InputError: The result has no path, or is for another robot.
    """
    mg = _meshcat().geometry
    what = scene if isinstance(scene, Shown) else shown(scene)
    check_result(what, result)
    robot = what.robot
    num_frames = max(2, int(round(duration * fps)) + 1)
    qs = result.path(np.linspace(0.0, 1.0, num_frames))

    for obstacle in what.obstacles:
        data = _obstacle_json(obstacle, max_faces)
        if data is not None:
            vis["obstacles"][obstacle.name].set_object(_scene_object(data))

    # The arm and its ghosts: one object, every mesh in it once.
    drawn_ghosts = np.asarray(result.control_points) if ghosts else np.zeros((0, robot.num_joints))
    drawing = _RobotDrawing(robot, max_faces, min(ghost_faces, max_faces) if ghosts else None)
    node = vis[ROBOT_PATH]
    node.set_object(_scene_object(drawing.scene_json(qs[0], drawn_ghosts)))
    repetitions = 2**31 - 1 if loop else 1
    node.window.send(_Command(drawing.animation(qs, fps, True, repetitions, node.path.lower())))

    # End-effector trace (dense, from the path itself), as a thin tube: WebGL
    # draws lines one pixel wide whatever their linewidth.
    trace = robot.tool_positions(result.path(np.linspace(0.0, 1.0, 400)))
    vis["trace"].set_object(
        _tube(trace, 0.004 * robot.reach), mg.MeshLambertMaterial(color=TRACE_COLOR)
    )

    _draw_targets(vis, what, result, robot)
    _draw_constraints(vis, what, result, robot)

    # Camera on the whole scene. The viewer's orbit controls always look at the
    # world origin, so the drawing (all under /meshcat) is moved to centre it.
    planar = is_planar(what, result)
    swept = [skeleton(robot, q) for q in np.vstack([qs[::5], drawn_ghosts])]
    lo, hi = _bounds(what, np.vstack(swept))
    centre = 0.5 * (lo + hi)
    if planar:
        z = float(np.mean(trace[:, 2]))
        centre[2] = z
        hi[2] = min(hi[2], z + robot.reach)  # long extruded obstacles: keep the camera low
    direction = np.asarray(view if view is not None else default_view(what, trace, planar))
    direction = direction / np.linalg.norm(direction)
    fov = 6.0 if planar else 40.0  # from far above: little perspective on extrusions
    radius = 0.5 * float(np.linalg.norm((hi - lo)[:2] if planar else hi - lo))
    distance = 1.1 * radius / np.tan(np.radians(fov / 2)) + (hi[2] - centre[2] if planar else 0)
    offset = distance * direction
    vis.set_transform(pin.SE3(np.eye(3), -centre).homogeneous)
    camera = vis["/Cameras/default/rotated/<object>"]
    # The camera lives in a y-up frame: world (x, y, z) is (x, z, -y) there.
    camera.set_property("position", [float(offset[0]), float(offset[2]), float(-offset[1])])
    camera.set_property("fov", fov)
    camera.set_property("near", float(distance / 200))  # depth precision at this range
    camera.set_property("far", float(4 * (distance + radius)))
    vis["/Grid"].set_property("visible", False)  # the scenes have no floor at z = 0
    vis["/Axes"].set_property("visible", False)
    background = vis["/Background"]
    background.set_property("top_color", [1.0, 1.0, 1.0])
    background.set_property("bottom_color", [0.82, 0.84, 0.88])
    return {
        "frames": qs,
        "trace": trace,
        "ghosts": drawn_ghosts,
        "bounds": (lo, hi),
        "planar": planar,
    }


def _triad(vis, path: str, placement: pin.SE3, length: float, opacity: float) -> None:
    """Three thin boxes along a placement's x (red), y (green) and z (blue) axes."""
    mg = _meshcat().geometry
    width = 0.08 * length
    for axis, color in enumerate((0xE53935, 0x43A047, 0x1E88E5)):
        size = [width, width, width]
        size[axis] = length
        offset = np.zeros(3)
        offset[axis] = 0.5 * length
        node = vis[f"{path}/{'xyz'[axis]}"]
        node.set_object(
            mg.Box(size), mg.MeshLambertMaterial(color=color, opacity=opacity, transparent=True)
        )
        node.set_transform((placement * pin.SE3(np.eye(3), offset)).homogeneous)


def _draw_targets(vis, what: Shown, result, robot) -> None:
    """Frames at the end targets of the given end conditions (a goal set's
    reached member solid, the others faint: ``result.solver_stats`` names the
    member reached), else at the tool placements the path starts and ends at."""
    length = 0.06 * robot.reach
    control_points = np.asarray(result.control_points)
    for label, end, q in (
        ("start", what.start, control_points[0]),
        ("goal", what.goal, control_points[-1]),
    ):
        if end is None:
            placements, chosen = [robot.tool_placement(q)], None
        else:
            placements = end.target_placements(robot)
            chosen = result.solver_stats.get(f"{label}_member")
        for i, placement in enumerate(placements):
            solid = chosen is None or i == chosen
            _triad(vis, f"targets/{label}/{i}", placement, length, 1.0 if solid else 0.25)


def _draw_constraints(vis, what: Shown, result, robot) -> None:
    """Each path constraint's glyph: a cone at the tool point of the start
    (apex there, opening along the allowed direction)."""
    mg = _meshcat().geometry
    tip = robot.tool_position(np.asarray(result.control_points)[0])
    for i, constraint in enumerate(what.path_constraints):
        glyph = constraint.glyph()
        if not glyph or "cone" not in glyph:
            continue
        direction = np.asarray(glyph["cone"]["direction"], dtype=float)
        angle = min(float(glyph["cone"]["half_angle"]), np.radians(80))
        height = 0.15 * robot.reach
        # meshcat's cylinder runs along its local y axis; turn y onto the direction.
        rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), direction).matrix()
        centre = tip + 0.5 * height * direction
        node = vis[f"constraints/{i}"]
        node.set_object(
            mg.Cylinder(height, radiusTop=height * np.tan(angle), radiusBottom=0.0),
            mg.MeshLambertMaterial(color=0xFB8C00, opacity=0.3, transparent=True),
        )
        node.set_transform(pin.SE3(rotation, centre).homogeneous)


def _tube(points: np.ndarray, radius: float, sides: int = 8):
    """A meshcat triangle mesh of a tube of ``radius`` along a polyline (P, 3)."""
    import meshcat.geometry as mg

    keep = np.r_[True, np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9 * radius]
    points = points[keep]
    if len(points) < 2:
        points = np.vstack([points[0], points[0] + [0.0, 0.0, radius]])
    tangent = np.gradient(points, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    vertices = []
    normal = np.cross(tangent[0], [0.0, 0.0, 1.0] if abs(tangent[0][2]) < 0.9 else [1.0, 0, 0])
    for p, t in zip(points, tangent, strict=True):
        normal = normal - t * (normal @ t)  # carried along the curve: no twist
        normal /= np.linalg.norm(normal)
        binormal = np.cross(t, normal)
        for a in np.linspace(0.0, 2 * np.pi, sides, endpoint=False):
            vertices.append(p + radius * (np.cos(a) * normal + np.sin(a) * binormal))
    faces = []
    for i in range(len(points) - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            faces += [[a, b, a + sides], [b, b + sides, a + sides]]
    return mg.TriangularMeshGeometry(np.array(vertices), np.array(faces))


# ------------------------------------------------------------ offline page
class _Recorder:
    """Stands in for meshcat's ZMQ server: keeps the scene tree in memory.

    Commands go through the server's own request handler
    (``ZMQWebSocketBridge.handle_zmq``), so ``static_html()`` is meshcat's
    export, byte for byte, without a server process or a port.
    """

    def __init__(self):
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.websocket_pool: set = set()
        self.zmq_socket = self  # the handler answers through .send(bytes)
        self.web_url = "(offline)"
        self._reply = b""

    # the server's socket
    def send(self, data: bytes) -> None:
        self._reply = data

    def forward_to_websockets(self, frames) -> None:  # no browser connected
        pass

    def request(self, frames: list[bytes]) -> bytes:
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

        ZMQWebSocketBridge.handle_zmq(self, frames)
        return self._reply


class _OfflineWindow:
    """The ``window`` of a ``meshcat.Visualizer``, talking to a :class:`_Recorder`."""

    def __init__(self):
        self.server = _Recorder()
        self.web_url = self.server.web_url

    def send(self, command) -> None:
        import umsgpack

        data = command.lower()
        reply = self.server.request(
            [data["type"].encode(), data["path"].encode(), umsgpack.packb(data)]
        )
        if reply != b"ok":
            raise RuntimeError(f"meshcat command {data['type']!r} failed: {reply!r}")

    def get_scene(self) -> str:
        return self.server.request([b"get_scene"]).decode("utf-8")

    def close(self) -> None:
        pass


# -------------------------------------------------------------- public API
def write_html(
    result,
    planner,
    path: str | Path,
    *,
    obstacles: Sequence | None = None,
    start=None,
    goal=None,
    path_constraints: Sequence | None = None,
    **options,
) -> Path:
    """Write a self-contained HTML page playing a planned path.

    Args:
        result: A found :class:`~varplan_pin.planning.result.Result`.
        planner: What it was planned with: the
            :class:`~varplan_pin.planning.planner.Planner` (its robot and
            obstacles are drawn), a :class:`~varplan_pin.scene.Scene` (also
            its end conditions and path constraints), or a
            :class:`~varplan_pin.robots.robot.Robot` (with ``obstacles``).
        path: Output ``.html`` file (folders are created).
        obstacles: Obstacles drawn instead of the planner's.
        start: Start condition whose targets are drawn as frames; without
            one, a frame at the tool where the path starts.
        goal: Goal condition likewise (a goal set: every member, the one
            reached solid); without one, a frame where the path ends.
        path_constraints: Path constraints drawn as glyphs.
        **options: Passed to :func:`draw`: ``fps``, ``duration`` [s],
            ``ghosts``, ``loop``, ``view``, ``max_faces``, ``ghost_faces``.

    Returns:
        The written path. The page embeds meshcat's viewer and every mesh,
        loads nothing from the network and opens in any browser.

    Raises:
        InputError: The result has no path, or is for another robot.
    """
    meshcat = _meshcat()
    what = shown(planner, obstacles, start, goal, path_constraints)
    vis = meshcat.Visualizer(window=_OfflineWindow())
    draw(vis, what, result, **options)
    path = Path(path)
    write_text(path, vis.static_html(), "the HTML page")  # whole or not at all
    return path


def show(
    result,
    planner,
    *,
    obstacles: Sequence | None = None,
    start=None,
    goal=None,
    path_constraints: Sequence | None = None,
    zmq_url: str | None = None,
    open: bool = False,
    wait: bool = False,
    **options,
):
    """Play a planned path in a live meshcat viewer on localhost and print its URL.

    Args:
        result: A found result.
        planner: What it was planned with (see :func:`write_html`).
        obstacles: Obstacles drawn instead of the planner's.
        start: Start condition drawn (see :func:`write_html`).
        goal: Goal condition drawn.
        path_constraints: Path constraints drawn.
        zmq_url: An already running ``meshcat-server``; by default a new one is
            started (it stops when this Python process exits).
        open: Open the viewer's page in the default web browser.
        wait: Block until interrupted (Ctrl-C, SIGTERM or SIGHUP), for
            command-line use; the server started here is then stopped
            before returning (or before ``SystemExit(128 + signal)``).
        **options: Passed to :func:`draw`.

    Returns:
        The ``meshcat.Visualizer`` (``vis.url()`` is the page; in a notebook,
        ``vis.jupyter_cell()`` shows it inline).
    """
    meshcat = _meshcat()
    what = shown(planner, obstacles, start, goal, path_constraints)
    check_result(what, result)  # before a server is started for nothing
    with _signals_exit(wait):
        vis = meshcat.Visualizer(zmq_url=zmq_url)
        server = getattr(vis.window, "server_proc", None)  # None for a server given by zmq_url
        try:
            draw(vis, what, result, **options)
            print(f"meshcat viewer: {vis.url()}", flush=True)
            if open:
                vis.open()
            if wait:
                _wait_until_stopped()
        except BaseException:
            _stop(server)  # a failed draw or a stop: the server goes with it
            raise
    if wait:
        _stop(server)
    return vis


@contextlib.contextmanager
def _signals_exit(active: bool):
    """Within the context, SIGTERM and SIGHUP are a normal exit.

    The server runs in its own session (meshcat starts it so), so a signal
    that ends this process does not reach it, and meshcat's own clean-up
    runs only at a normal exit: SIGTERM and SIGHUP become ``SystemExit``
    with 128 + the signal's number, and the caller stops the server. Set
    before the server starts, so a signal at any moment after is handled.
    """
    import signal
    import threading

    def stop(signum, frame):
        raise SystemExit(128 + signum)

    previous = {}
    if active and threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _wait_until_stopped() -> None:
    """Block until Ctrl-C (or a signal :func:`_signals_exit` turns into an exit)."""
    import time

    print("press Ctrl-C to stop", file=sys.stderr, flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass


def _stop(server) -> None:
    """Terminate the meshcat server process ``server`` (if any) and reap it."""
    if server is None or server.poll() is not None:
        return
    import subprocess

    server.terminate()
    try:
        server.wait(timeout=5)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait()


def static_html(scene, result, path: str | Path, **options) -> Path:
    """Write the HTML page of ``result`` planned in ``scene``: :func:`write_html`.

    Args:
        scene: The scene the result was planned for (its end conditions and
            path constraints are drawn).
        result: A found result.
        path: Output ``.html`` file (folders are created).
        **options: Passed to :func:`draw`.

    Returns:
        The written path.
    """
    return write_html(result, scene, path, **options)


def serve(scene, result, *, zmq_url: str | None = None, wait: bool = False, **options):
    """Show ``result`` planned in ``scene`` in a live meshcat viewer: :func:`show`."""
    return show(result, scene, zmq_url=zmq_url, wait=wait, **options)
