"""Atomic output folders (files.output_folder): whole or nothing, locked, overwrite only our own."""
import os
import signal
import subprocess
import sys
import time

import pytest

from rgbddog.errors import InputError
from rgbddog.files import MARKER, check_output_folder, output_folder


def _write(out, name="a.txt", text="new", **kw):
    with output_folder(out, **kw) as tmp:
        (tmp / name).write_text(text)


def test_folder_appears_whole_with_marker(tmp_path):
    out = tmp_path / "pred"
    _write(out, info={"written_by": "test"})
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", MARKER]
    assert "written_by" in (out / MARKER).read_text()
    assert not list(tmp_path.glob(".pred*"))          # no temp folder, no lock left


def test_non_empty_refused_unless_overwrite_which_replaces_whole(tmp_path):
    out = tmp_path / "pred"
    _write(out, "old.txt")
    with pytest.raises(InputError, match="not empty.*--overwrite"):
        _write(out)
    _write(out, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", MARKER]   # the old run's file is gone


def test_overwrite_refuses_a_folder_we_did_not_write(tmp_path):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "chapter1.tex").write_text("x")
    with pytest.raises(InputError, match="did not write.*chapter1.tex"):
        _write(out, overwrite=True)
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "joints3d.csv").write_text("x")       # an output from before the marker existed
    _write(tmp_path / "old", overwrite=True, ours=("joints3d.csv",))
    assert (tmp_path / "old" / "a.txt").is_file()


def test_failure_inside_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "pred"
    _write(out, "old.txt")
    with pytest.raises(RuntimeError):
        with output_folder(out, overwrite=True) as tmp:
            (tmp / "half.txt").write_text("x")
            raise RuntimeError("disk full")
    assert sorted(p.name for p in out.iterdir()) == ["old.txt", MARKER]
    assert not list(tmp_path.glob(".pred*"))


def test_file_in_the_way_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        check_output_folder(tmp_path / "f")


def test_a_live_run_locks_the_folder(tmp_path):
    out = tmp_path / "pred"
    with output_folder(out):
        with pytest.raises(InputError, match="another rgbddog run"):
            _write(out)
    _write(out, overwrite=True)


_WRITER = """
import sys, time
from rgbddog.files import output_folder
with output_folder(sys.argv[1]) as tmp:
    (tmp / "joints3d.csv").write_text("half")
    print("writing", flush=True)
    time.sleep(60)
"""


def test_kill_9_midway_leaves_no_folder_and_the_next_run_cleans_up(tmp_path):
    out = tmp_path / "pred"
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(out)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    assert list(tmp_path.glob(".pred.*.tmp")) and (tmp_path / ".pred.lock").exists()
    _write(out)                                        # the dead run's lock and temp folder are taken over
    assert (out / "a.txt").is_file() and not list(tmp_path.glob(".pred*"))
