"""``pipe export -o`` writes regular files only, atomically, and never replaces a special file or a link.

Issue 29 (broken 5): ``-o model.fifo`` turned a FIFO into a regular file (its reader got 0 bytes),
as root ``-o /dev/stdout`` replaced the ``/dev/stdout`` link itself, and ``-o`` onto a link replaced
the link. Weak 15: a folder, a missing parent, a read-only folder, an empty name or a 300-character
name gave raw tracebacks.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

import pytest

from pipeline.outfile import OutputFileError, is_stdout, write_file


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".pipe-"))


def test_a_fifo_is_refused_and_stays_a_fifo(tmp_path):
    fifo = tmp_path / "model.fifo"
    os.mkfifo(fifo)
    with pytest.raises(OutputFileError, match=r"model.fifo: it is a FIFO \(named pipe\), which -o never replaces"):
        write_file(fifo, b"x")
    assert stat.S_ISFIFO(fifo.lstat().st_mode) and leftovers(tmp_path) == []


def test_dev_stdout_and_links_into_dev_are_refused_and_kept(tmp_path):
    if os.path.islink("/dev/stdout"):
        with pytest.raises(OutputFileError, match="system path, where -o never writes.*'-o -'"):
            write_file("/dev/stdout", b"x")
        assert os.path.islink("/dev/stdout")
    link = tmp_path / "out"
    link.symlink_to("/dev/null")
    with pytest.raises(OutputFileError, match="/dev/null is a system path"):
        write_file(link, b"x")
    assert link.is_symlink() and os.readlink(link) == "/dev/null"
    with pytest.raises(OutputFileError, match="system path"):
        write_file("/dev/narmax-pipe-test-file", b"x")
    assert not os.path.lexists("/dev/narmax-pipe-test-file")


def test_a_link_is_written_through_and_kept(tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "model.h"
    target.write_bytes(b"old")
    target.chmod(0o640)
    link = tmp_path / "model.h"
    link.symlink_to("real/model.h")
    assert write_file(link, b"new") == target.resolve()
    assert link.is_symlink() and os.readlink(link) == "real/model.h"
    assert target.read_bytes() == b"new" and stat.S_IMODE(target.stat().st_mode) == 0o640
    assert leftovers(tmp_path) == [] and leftovers(tmp_path / "real") == []


def test_a_dangling_link_or_a_link_to_a_fifo_is_refused(tmp_path):
    dangling = tmp_path / "gone.h"
    dangling.symlink_to(tmp_path / "nowhere.h")
    with pytest.raises(OutputFileError, match="symbolic link to .*nowhere.h, which does not exist"):
        write_file(dangling, b"x")
    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "to_pipe").symlink_to("pipe")
    with pytest.raises(OutputFileError, match="symbolic link to .*pipe, a FIFO"):
        write_file(tmp_path / "to_pipe", b"x")
    assert not (tmp_path / "nowhere.h").exists() and stat.S_ISFIFO((tmp_path / "pipe").lstat().st_mode)


def test_a_regular_file_is_replaced_whole_with_its_mode(tmp_path):
    out = tmp_path / "model.py"
    out.write_bytes(b"old")
    out.chmod(0o600)
    assert write_file(out, b"new contents") == out
    assert out.read_bytes() == b"new contents" and stat.S_IMODE(out.stat().st_mode) == 0o600
    fresh = write_file(tmp_path / "fresh.py", b"1")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o666 & ~mask and leftovers(tmp_path) == []


def test_a_failure_while_writing_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    out = tmp_path / "model.py"
    out.write_bytes(b"old")

    def no_space(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", no_space)
    with pytest.raises(OutputFileError, match="model.py: the disk is full") as info:
        write_file(out, b"new")
    assert info.value.exit_code == 1
    assert out.read_bytes() == b"old" and leftovers(tmp_path) == []


@pytest.mark.parametrize(("name", "says"), [
    ("", "not a file name"), (".", "not a file name"), ("sub/", "not a file name"),
    ("a_folder", "it is a folder; give a file name"),
    ("missing/model.h", "the folder .*missing does not exist"),
    ("plain.txt/model.h", "the folder .*plain.txt is not a folder"),
    ("m" * 300 + ".h", "its name is 302 bytes long, more than the 255"),
])
def test_bad_names_are_clear_errors(tmp_path, monkeypatch, name, says):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_folder").mkdir()
    (tmp_path / "plain.txt").write_text("mine")
    with pytest.raises(OutputFileError, match=says):
        write_file(name, b"x")
    assert not (tmp_path / "missing").exists() and (tmp_path / "plain.txt").read_text() == "mine"
    assert leftovers(tmp_path) == []


def test_a_read_only_folder_is_a_clear_error(tmp_path, monkeypatch):
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() == 0:  # root writes anywhere: make the folder refuse as a read-only one does
        def refuse(*args, **kwargs):
            raise PermissionError(13, "Permission denied")

        monkeypatch.setattr(tempfile, "mkstemp", refuse)
    else:
        folder.chmod(0o500)
    try:
        with pytest.raises(OutputFileError, match=r"ro/model.h: cannot create a file in .*ro \(Permission denied\)"):
            write_file(folder / "model.h", b"x")
    finally:
        folder.chmod(0o700)
    assert list(folder.iterdir()) == []


def test_dash_is_the_standard_output():
    assert is_stdout("-") and is_stdout(Path("-")) and not is_stdout("./-")
