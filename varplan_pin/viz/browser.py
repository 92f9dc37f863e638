"""A screenshot of a page in headless Chromium: what a browser shows of it.

Used to check that a written page draws (a blank canvas is a broken page)
and to make pictures of a plan for reports. Needs a ``chromium`` executable
(Debian: ``apt-get install chromium``); nothing is fetched from the network.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

#: Flags that run Chromium headless in a container, with no network at all.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # The page must draw from the file alone.
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--proxy-server=127.0.0.1:9",
)


@dataclass(frozen=True)
class Screenshot:
    """A page's screenshot and what taking it cost.

    Attributes:
        path: The PNG written.
        wall_s: Wall-clock time of the browser run [s] (start to exit).
        cpu_s: CPU time of the browser's processes [s] (user + system): less
            sensitive than ``wall_s`` to other work on the machine.
    """

    path: Path
    wall_s: float
    cpu_s: float


def find_chromium() -> str | None:
    """The Chromium executable on ``PATH`` (``chromium``, ``chromium-browser``), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot(
    page: str | Path,
    png: str | Path,
    *,
    size: tuple[int, int] = (800, 600),
    virtual_time_ms: int = 10_000,
    timeout_s: float = 300.0,
    chromium: str | None = None,
) -> Screenshot:
    """Open ``page`` in headless Chromium and save what it shows as ``png``.

    Args:
        page: An HTML file.
        png: The screenshot to write.
        size: Window width and height [px].
        virtual_time_ms: The page's own time before the picture is taken
            [ms]: its timers and animations run this long (the browser's
            ``--virtual-time-budget``), however long the machine takes.
        timeout_s: Stop the browser after this wall-clock time [s] (a safety net).
        chromium: The browser executable (:func:`find_chromium` by default).

    Returns:
        The :class:`Screenshot`.

    Raises:
        FileNotFoundError: No Chromium found.
        RuntimeError: The browser wrote no screenshot (its last output is quoted).
        subprocess.TimeoutExpired: The browser ran longer than ``timeout_s``.
    """
    chromium = chromium or find_chromium()
    if chromium is None:
        raise FileNotFoundError("no chromium executable found (apt-get install chromium)")
    png = Path(png).resolve()
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="varplan-chromium-") as profile:
        command = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={size[0]},{size[1]}",
            f"--virtual-time-budget={int(virtual_time_ms)}",
            f"--screenshot={png}",
            Path(page).resolve().as_uri(),
        ]
        with tempfile.TemporaryFile() as log:
            start = time.perf_counter()
            browser = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
            cpu = _session_cpu(browser, start + timeout_s)
            wall = time.perf_counter() - start
            log.seek(0)
            output = log.read().decode(errors="replace")
    if not png.exists():
        raise RuntimeError(f"chromium wrote no screenshot: {output[-2000:]}")
    return Screenshot(png, wall, cpu)


def _session_cpu(browser: subprocess.Popen, deadline: float) -> float:
    """Wait for ``browser`` (a session leader) and return its session's CPU time [s].

    Chromium's helper processes are not all reaped by their parents, so the
    kernel's children accounting misses them: each process of the session is
    sampled from ``/proc`` until it exits (a process's last 50 ms are missed).
    """
    ticks = os.sysconf("SC_CLK_TCK")
    seen: dict[int, int] = {}
    while browser.poll() is None:
        if time.perf_counter() > deadline:
            os.killpg(browser.pid, signal.SIGKILL)
            browser.wait()
            raise subprocess.TimeoutExpired(browser.args, deadline)
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue  # gone meanwhile
            if int(fields[3]) == browser.pid:  # the session id
                seen[int(entry.name)] = int(fields[11]) + int(fields[12])  # utime + stime
        time.sleep(0.05)
    return sum(seen.values()) / ticks


def drawn(png: str | Path, controls_px: int = 24):
    """Which pixels of a meshcat page's screenshot show something: a boolean (H, W) array.

    The page's background is a light grey gradient (every channel above 200,
    hardly any saturation); a pixel is drawn if it is darker than that or
    coloured. The top ``controls_px`` rows (meshcat's "Open Controls" bar)
    are never counted.
    """
    import numpy as np
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    darker = rgb.min(axis=2) < 180
    coloured = (rgb.max(axis=2) - rgb.min(axis=2)) > 40
    mask = darker | coloured
    mask[:controls_px] = False
    return mask
