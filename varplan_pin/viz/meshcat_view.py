"""Meshcat views of a planned motion: a self-contained HTML page or a live viewer.

The scene is drawn as in the paper's figures: the robot (its visual meshes, or
the box links of a DH robot) moving along the path, the obstacles in red, the
end-effector trace as a thin tube and the control configurations as
semi-transparent ghosts. The robot and the obstacles go through Pinocchio's
:class:`~pinocchio.visualize.MeshcatVisualizer`; the motion is a meshcat
animation (play / pause / scrub under "Animations" in the page's controls).

:func:`static_html` needs no server: it records the meshcat commands in
memory and exports them exactly as meshcat's own server does for
``Visualizer.static_html()`` (the viewer's JavaScript and every mesh are
embedded, so the page opens offline). :func:`serve` starts meshcat's server
on localhost. meshcat is imported only inside these functions.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from varplan_pin.core.files import write_text
from varplan_pin.viz.common import check_result, default_view, is_planar, skeleton, surface_points

OBSTACLE_COLOR = (0.85, 0.12, 0.12, 1.0)
ROBOT_COLOR = (0.15, 0.35, 0.85, 1.0)  # links of robots made of primitives (DH robots)
GHOST_COLOR = (0.15, 0.35, 0.85, 0.22)
TRACE_COLOR = 0x108020


def _meshcat():
    """meshcat, imported without its warning about pyzmq's deprecated ioloop."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.servers.zmqserver  # noqa: F401
    return meshcat


def _all_primitives(geometry_model: pin.GeometryModel) -> bool:
    import coal

    return all(isinstance(g.geometry, coal.ShapeBase) for g in geometry_model.geometryObjects)


def _obstacle_model(scene) -> pin.GeometryModel:
    model = pin.GeometryModel()
    for obstacle in scene.obstacles:
        # Meshes come as a Coal BVH already scaled; the visualizer draws its triangles.
        obj = pin.GeometryObject(obstacle.name, 0, obstacle.placement, obstacle.geometry())
        obj.meshColor = np.asarray(OBSTACLE_COLOR)
        model.addGeometryObject(obj)
    return model


def _bounds(scene, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box around ``points`` and the obstacles [m]."""
    allp = np.vstack([points] + [surface_points(o, 8) for o in scene.obstacles])
    return allp.min(axis=0), allp.max(axis=0)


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
) -> dict:
    """Draw the scene and the planned motion into a meshcat ``Visualizer``.

    Args:
        vis: A ``meshcat.Visualizer`` (live, or the in-memory one of :func:`static_html`).
        scene: The scene the result was planned for.
        result: A found :class:`~varplan_pin.planning.result.Result`.
        fps: Animation frame rate.
        duration: Animation length [s]; the path is resampled uniformly in ``s``.
        ghosts: Draw the control configurations as semi-transparent ghosts.
        loop: Repeat the animation (else it plays once and stops at the goal).
        view: Camera direction from the scene centre (world frame); by default
            from above for planar scenes, oblique otherwise.

    Returns:
        What was drawn: ``frames`` (configurations animated), ``trace`` (tool
        positions, (F, 3)), ``ghosts`` (control configurations drawn),
        ``bounds`` (scene box), ``planar``.
    """
    from pinocchio.visualize import MeshcatVisualizer

    meshcat = _meshcat()
    mg = meshcat.geometry

    check_result(scene, result)
    robot = scene.robot
    num_frames = max(2, int(round(duration * fps)) + 1)
    qs = result.path(np.linspace(0.0, 1.0, num_frames))

    # Obstacles: a visualizer of a model with no joint, drawn once.
    obstacles = MeshcatVisualizer(pin.Model(), None, _obstacle_model(scene))
    obstacles.initViewer(viewer=vis)
    obstacles.loadViewerModel(rootNodeName="obstacles")
    obstacles.display(np.zeros(0))

    # Ghosts: the collision geometry (small, and recolourable even where the
    # visual meshes carry their own materials) at each control configuration.
    drawn_ghosts = np.asarray(result.control_points) if ghosts else np.zeros((0, robot.num_joints))
    if len(drawn_ghosts):
        ghost = MeshcatVisualizer(robot.model, None, robot.collision_model)
        ghost.initViewer(viewer=vis)
        for i, q in enumerate(drawn_ghosts):
            ghost.loadViewerModel(rootNodeName=f"ghosts/p{i:02d}", visual_color=GHOST_COLOR)
            ghost.display(q)

    # The moving robot, animated along the path.
    color = ROBOT_COLOR if _all_primitives(robot.visual_model) else None
    arm = MeshcatVisualizer(robot.model, None, robot.visual_model)
    arm.initViewer(viewer=vis)
    arm.loadViewerModel(rootNodeName="robot", visual_color=color)
    arm.display(qs[0])
    animation = meshcat.animation.Animation(default_framerate=fps)
    for i, q in enumerate(qs):
        with animation.at_frame(vis, i) as frame:
            arm.viewer = frame
            arm.display(q)
    arm.viewer = vis
    vis.set_animation(animation, play=True, repetitions=2**31 - 1 if loop else 1)

    # End-effector trace (dense, from the path itself), as a thin tube: WebGL
    # draws lines one pixel wide whatever their linewidth.
    trace = robot.tool_positions(result.path(np.linspace(0.0, 1.0, 400)))
    vis["trace"].set_object(
        _tube(trace, 0.004 * robot.reach), mg.MeshLambertMaterial(color=TRACE_COLOR)
    )

    _draw_targets(vis, scene, result, robot)
    _draw_constraints(vis, scene, result, robot)

    # Camera on the whole scene. The viewer's orbit controls always look at the
    # world origin, so the drawing (all under /meshcat) is moved to centre it.
    planar = is_planar(scene, result)
    swept = [skeleton(robot, q) for q in np.vstack([qs[::5], drawn_ghosts])]
    lo, hi = _bounds(scene, np.vstack(swept))
    centre = 0.5 * (lo + hi)
    if planar:
        z = float(np.mean(trace[:, 2]))
        centre[2] = z
        hi[2] = min(hi[2], z + robot.reach)  # long extruded obstacles: keep the camera low
    direction = np.asarray(view if view is not None else default_view(scene, trace, planar))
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


def _draw_targets(vis, scene, result, robot) -> None:
    """Frames at every end target; a goal set's reached member drawn solid,
    the others faint (``result.solver_stats`` names the member reached)."""
    length = 0.06 * robot.reach
    for label, end in (("start", scene.start), ("goal", scene.goal)):
        chosen = result.solver_stats.get(f"{label}_member")
        placements = end.target_placements(robot)
        for i, placement in enumerate(placements):
            solid = chosen is None or i == chosen
            _triad(vis, f"targets/{label}/{i}", placement, length, 1.0 if solid else 0.25)


def _draw_constraints(vis, scene, result, robot) -> None:
    """Each path constraint's glyph: a cone at the tool point of the start
    (apex there, opening along the allowed direction)."""
    mg = _meshcat().geometry
    tip = robot.tool_position(np.asarray(result.control_points)[0])
    for i, constraint in enumerate(getattr(scene, "path_constraints", ())):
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


def static_html(scene, result, path: str | Path, **options) -> Path:
    """Write a self-contained HTML page playing ``result`` in ``scene``.

    Args:
        scene: The scene the result was planned for.
        result: A found result.
        path: Output ``.html`` file (folders are created).
        **options: Passed to :func:`draw` (``fps``, ``duration``, ``ghosts``, ...).

    Returns:
        The written path. The page embeds meshcat's viewer and every mesh and
        loads nothing from the network.
    """
    meshcat = _meshcat()
    vis = meshcat.Visualizer(window=_OfflineWindow())
    draw(vis, scene, result, **options)
    path = Path(path)
    write_text(path, vis.static_html(), "the HTML page")  # whole or not at all
    return path


def serve(scene, result, *, zmq_url: str | None = None, wait: bool = False, **options):
    """Show ``result`` in a live meshcat viewer on localhost and print its URL.

    Args:
        scene: The scene the result was planned for.
        result: A found result.
        zmq_url: An already running ``meshcat-server``; by default a new one is
            started (it stops when this Python process exits).
        wait: Block until interrupted (Ctrl-C, SIGTERM or SIGHUP), for
            command-line use; the server started here is then stopped
            before returning (or before ``SystemExit(128 + signal)``).
        **options: Passed to :func:`draw`.

    Returns:
        The ``meshcat.Visualizer``.
    """
    meshcat = _meshcat()
    vis = meshcat.Visualizer(zmq_url=zmq_url)
    server = getattr(vis.window, "server_proc", None)  # None for a server given by zmq_url
    try:
        draw(vis, scene, result, **options)
        print(f"meshcat viewer: {vis.url()}", flush=True)
        if wait:
            _wait_until_stopped()
    except BaseException:
        _stop(server)  # a failed draw or a stop: the server goes with it
        raise
    if wait:
        _stop(server)
    return vis


def _wait_until_stopped() -> None:
    """Block until Ctrl-C, SIGTERM or SIGHUP.

    The server runs in its own session (meshcat starts it so), so a signal
    that ends this process does not reach it, and meshcat's own clean-up
    runs only at a normal exit: SIGTERM and SIGHUP are turned into a normal
    exit (``SystemExit`` with 128 + the signal's number, after the caller
    has stopped the server).
    """
    import signal
    import threading
    import time

    def stop(signum, frame):
        raise SystemExit(128 + signum)

    handled = (signal.SIGTERM, signal.SIGHUP)
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, stop) for sig in handled}
    print("press Ctrl-C to stop", file=sys.stderr, flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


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
