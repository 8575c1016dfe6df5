"""Write a file the user named on the command line (``pipe export -o``): regular files only, atomically.

The rules, in the order they are checked:

* ``-`` is the standard output (the caller writes there; :func:`is_stdout`).
* An empty name, a folder, or a name the file system cannot hold (longer than its
  ``NAME_MAX``, 255 bytes on most) is refused with an :class:`OutputFileError`.
* The folder must exist: a missing parent is refused, never created.
* A symbolic link is written *through*: the file it points to is replaced, the link is kept.
  A link that points nowhere, or to anything but a regular file, is refused.
* A special file (FIFO, socket, device) is never replaced nor written into, and neither is
  anything a link reaches through ``/dev`` or ``/proc`` (``/dev/stdout`` is a link to
  ``/proc/self/fd/1``, which is whatever the standard output is): refused, with the hint to
  use ``-o -``, and a shell redirection for a FIFO.
* Otherwise the bytes go to a temporary file in the same folder (``.pipe-<random>.tmp``),
  fsynced, given the mode of the file it replaces (or the umask's for a new one), then
  renamed over the target in one step: a reader sees the old file or the new one, never
  half of it, and a failure leaves the old file as it was and no temporary behind. As with
  any rename, other hard links to the old file keep the old bytes.

Checking and renaming are two steps, so a target swapped for a special file between them is
replaced; the tool never creates that window itself.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from pathlib import Path

from pipeline.errors import PipeError


class OutputFileError(PipeError):
    """The output file cannot be written as asked; the message names it and says why."""

    exit_code = 2


def is_stdout(path: Path | str) -> bool:
    """``-o -``: the standard output."""
    return str(path) == "-"


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "a special file"


def _hops(path: Path) -> list[str]:
    """The paths a chain of symbolic links passes through, ``path`` first (at most 40, as the kernel)."""
    hops = [os.path.abspath(path)]
    while os.path.islink(hops[-1]) and len(hops) <= 40:
        hops.append(os.path.normpath(os.path.join(os.path.dirname(hops[-1]), os.readlink(hops[-1]))))
    return hops


_SYSTEM = ("/dev/", "/proc/")  # /dev/stdout -> /proc/self/fd/1 -> whatever fd 1 is: never a file to replace


def _target(path: Path, shown: str) -> tuple[Path, os.stat_result | None]:
    """The regular file to replace (a link's target) and its stat, or None when there is none yet."""
    _check_name(path, shown)
    hops = _hops(path)
    system = next((h for h in hops if h.startswith(_SYSTEM)), None)
    if system is not None:
        raise OutputFileError(f"cannot write {shown}: {system} is a system path, where -o never writes "
                              "(for the standard output use '-o -')")
    try:
        st = path.lstat()
    except FileNotFoundError:
        return path, None
    except OSError as exc:
        raise OutputFileError(f"cannot write {shown}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(st.st_mode):
        real = Path(os.path.realpath(path))
        try:
            st = real.stat()
        except OSError:
            raise OutputFileError(f"cannot write {shown}: it is a symbolic link to {hops[-1]}, which does not "
                                  "exist; give the file itself") from None
        if not stat.S_ISREG(st.st_mode):
            raise OutputFileError(f"cannot write {shown}: it is a symbolic link to {real}, {_kind(st.st_mode)}; "
                                  "-o writes regular files only (use '-o -' and redirect the output)")
        return real, st
    if stat.S_ISDIR(st.st_mode):
        raise OutputFileError(f"cannot write {shown}: it is a folder; give a file name")
    if not stat.S_ISREG(st.st_mode):
        raise OutputFileError(f"cannot write {shown}: it is {_kind(st.st_mode)}, which -o never replaces; "
                              "-o writes regular files only (use '-o -' and redirect the output)")
    return path, st


def _check_name(path: Path, shown: str) -> None:
    folder = path.parent
    if not folder.is_dir():
        what = "does not exist" if not folder.exists() else "is not a folder"
        raise OutputFileError(f"cannot write {shown}: the folder {folder} {what}")
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    size = len(os.fsencode(path.name))
    if size > limit:
        raise OutputFileError(f"cannot write {shown}: its name is {size} bytes long, more than the "
                              f"{limit} its file system allows")


def write_file(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` by the rules of this module; returns the file written (a link's target)."""
    text = str(path)
    if text in ("", ".") or text.endswith(os.sep):
        raise OutputFileError(f"cannot write {text!r}: not a file name")
    shown = text if len(text) <= 80 else f"{text[:60]}... ({len(text)} characters)"
    path = Path(path)
    target, st = _target(path, shown)
    if target != path:
        _check_name(target, shown)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".pipe-", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise OutputFileError(f"cannot write {shown}: cannot create a file in {target.parent} "
                              f"({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        mode = stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        reason = "the disk is full" if exc.errno == errno.ENOSPC else exc.strerror or str(exc)
        error = OutputFileError(f"cannot write {shown}: {reason}")
        error.exit_code = 1
        raise error from None
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
