"""Reading a written meshcat page back: its commands and the robot's object."""

from __future__ import annotations

import base64
import re

import umsgpack


def commands(html: str) -> list[dict]:
    """The meshcat commands a page replays, decoded (msgpack)."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def robot_object(drawn: list[dict]) -> dict:
    """The three.js JSON of the robot and its ghosts (the ``set_object`` at /meshcat/robot)."""
    (command,) = [c for c in drawn if c["type"] == "set_object" and c["path"] == "/meshcat/robot"]
    return command["object"]


def hexcolor(rgba) -> int:
    """An RGBA colour in [0, 1] as three.js's integer colour."""
    return int(rgba[0] * 255) * 65536 + int(rgba[1] * 255) * 256 + int(rgba[2] * 255)
