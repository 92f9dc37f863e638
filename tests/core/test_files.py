"""Output files are written whole or not at all (temporary file + rename)."""

from __future__ import annotations

import os
import resource
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from varplan_pin.core.errors import OutputError, VarplanError
from varplan_pin.core.files import atomic_output, write_text


def test_a_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    out = tmp_path / "r.json"
    out.write_text("old")
    write_text(out, "new content")
    assert out.read_text() == "new content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_a_failing_block_leaves_the_old_file_and_no_temporary(tmp_path):
    out = tmp_path / "r.json"
    out.write_text("old")
    with pytest.raises(RuntimeError), atomic_output(out) as stream:
        stream.write("half of it")
        raise RuntimeError("the writer failed")
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_the_permissions_of_a_replaced_file_are_kept(tmp_path):
    out = tmp_path / "r.json"
    out.write_text("old")
    out.chmod(0o640)
    write_text(out, "new")
    assert stat.S_IMODE(out.stat().st_mode) == 0o640


def test_a_link_is_written_through(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


def test_a_folder_is_an_output_error(tmp_path):
    with pytest.raises(OutputError, match="is a folder"):
        write_text(tmp_path, "x")


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_a_full_device_is_one_line_and_the_device_stays():
    with pytest.raises(OutputError) as info:
        write_text("/dev/full", "x" * 100_000, "the result")
    assert isinstance(info.value, VarplanError) and isinstance(info.value, OSError)
    assert str(info.value) == "/dev/full: cannot write the result (No space left on device)"
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)  # not replaced by a file


def _limit_file_size():  # in the child: writes past 2 kB fail with EFBIG (a full disk's stand-in)
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (2048, 2048))


def test_a_write_that_runs_out_of_space_keeps_the_old_file(tmp_path):
    out = tmp_path / "r.json"
    out.write_text("old")
    code = (
        "from varplan_pin.core.files import write_text\n"
        "from varplan_pin.core.errors import OutputError\n"
        "try:\n"
        f"    write_text({str(out)!r}, 'x' * 100_000, 'the result')\n"
        "except OutputError as exc:\n"
        "    print(exc)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        preexec_fn=_limit_file_size,
        check=True,
    )
    assert "cannot write the result (File too large); the existing file is unchanged" in proc.stdout
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
