"""Files shipped with the package: DH robots, the MotionBenchMaker Panda and
problems, and the scenes (the paper's and others).

In the source tree they live in the top-level ``robots/`` and ``scenes/``
folders; a wheel carries them as ``varplan_pin/data/robots`` and
``varplan_pin/data/scenes`` (``setup.py`` maps the folders into the package).
Both are found here with :mod:`importlib.resources`, so that code never builds
paths from ``__file__``. The package must be installed as files (not zipped):
Coal and Pinocchio open meshes and URDFs by path.

Which shipped scenes are the paper's is fixed here (:data:`PAPER_SCENES`),
not read from the files: the paper has exactly these four, and a scene file
copied and edited by a user stays a scene file like any other. Every other
shipped scene (:func:`other_scenes`) is named ``scene:NAME``.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

KINDS = ("robots", "scenes")
#: The paper's scenes (Shukla et al. 2013, Sec. 6), in its order, by file stem.
PAPER_SCENES = ("planar_three_obstacles", "staggered_cubes", "shelves", "bars")


def folder(kind: str) -> Path:
    """The folder of shipped ``kind`` files (``"robots"`` or ``"scenes"``)."""
    if kind not in KINDS:
        raise ValueError(f"unknown data kind {kind!r}; expected one of {list(KINDS)}")
    packaged = Path(str(files(__name__) / kind))
    if packaged.is_dir():  # a wheel
        return packaged
    # A source checkout or an editable install: the top-level folder.
    return Path(str(files(__name__))).resolve().parents[1] / kind


def robot_file(*parts: str) -> Path:
    """A shipped robot file, e.g. ``robot_file("mbm_panda", "panda.urdf")``."""
    return folder("robots").joinpath(*parts)


def scene_file(*parts: str) -> Path:
    """A shipped scene file, e.g. ``scene_file("bars.yaml")``."""
    return folder("scenes").joinpath(*parts)


def shipped_scenes() -> dict[str, Path]:
    """Every shipped scene file by name (the file stem), sorted by name."""
    return {p.stem: p for p in sorted(folder("scenes").glob("*.yaml"))}


def paper_scenes() -> dict[str, Path]:
    """The paper's scenes by name, in the paper's order: ``{"planar_three_obstacles": ...}``."""
    shipped = shipped_scenes()
    return {name: shipped[name] for name in PAPER_SCENES if name in shipped}


def other_scenes() -> dict[str, Path]:
    """The shipped scenes that are not the paper's, by name: ``{"carry_upright": ...}``."""
    return {name: p for name, p in shipped_scenes().items() if name not in PAPER_SCENES}
