"""Files shipped with the package: DH robots, the MotionBenchMaker Panda and
problems, and the paper scenes.

In the source tree they live in the top-level ``robots/`` and ``scenes/``
folders; a wheel carries them as ``varplan_pin/data/robots`` and
``varplan_pin/data/scenes`` (``setup.py`` maps the folders into the package).
Both are found here with :mod:`importlib.resources`, so that code never builds
paths from ``__file__``. The package must be installed as files (not zipped):
Coal and Pinocchio open meshes and URDFs by path.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

KINDS = ("robots", "scenes")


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


def paper_scenes() -> dict[str, Path]:
    """The paper's scenes by name (the file stem): ``{"bars": .../bars.yaml, ...}``."""
    return {p.stem: p for p in sorted(folder("scenes").glob("*.yaml"))}
