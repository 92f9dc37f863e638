"""Scene files: YAML in and out, the packaged scenes, and the one-call :func:`plan`.

This layer sits on top of the library: it reads a file into the objects the
planner takes (:class:`~varplan_pin.robots.Robot`,
:class:`~varplan_pin.geometry.Obstacle`, end conditions, options) and never
the reverse.
"""

from varplan_pin.scene.scene import Scene, plan
from varplan_pin.scene.yaml_format import load_scene, packaged_scenes, scene_from_dict

__all__ = ["Scene", "load_scene", "packaged_scenes", "plan", "scene_from_dict"]
