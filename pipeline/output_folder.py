"""The run's output folder: stage folders of hard links to cache files, and ``summary.json``.

The output folder is the user's (``output: .`` is the project itself), so a run
touches only the files narmax-pipe wrote there, as git's index or DVC's ``outs``
list what they track:

- every stage folder it writes carries a marker file (:data:`MARKER`) that
  lists, by relative path and inode, the files the stage wrote there. Only
  those are ever replaced or removed; every other file in the folder is the
  user's and stays, a rerun included, and so is a listed file the user saved
  over (another inode and other bytes than the tool wrote). A file of the
  user's where the stage now writes one of its own is refused with
  :class:`ForeignOutput`, naming it, before anything changes;
- a folder without the marker is never touched, whatever ``summary.json``
  says: unless it is empty it is refused, naming the folder and its files. A
  marker written before markers listed files (``{"stage", "key"}``) counts as
  listing the files that are hard links to its entry's files;
- ``summary.json`` is replaced only if it is a run summary (a JSON object with
  the keys every summary has);
- the output folder is never the cache or inside it (:func:`check_place`),
  and a path that is not a folder is refused, naming it.

A new stage folder is built aside and renamed into place, with its marker. An
existing one is updated file by file: the marker first lists the old and new
files together, each new file is linked under a temporary name and renamed
over its place, the files no longer written are removed, and the marker then
lists the new files alone; a run killed in between leaves a marker that still
lists every file of the tool's there.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import stat
import tempfile
import uuid
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline import integrity
from pipeline.errors import ConfigError, PipeError, Problem

MARKER = ".narmax-pipe-output"
SUMMARY = "summary.json"
SUMMARY_KEYS = frozenset({"pipeline", "config", "cache", "output", "stages"})
SHOWN = 5  # foreign files named in an error; the rest are counted


class ForeignOutput(PipeError):
    """A path in the output folder that narmax-pipe did not write and will not replace."""

    def __init__(self, path: Path, what: str):
        super().__init__(f"output folder: {path} was not written by narmax-pipe ({what}); refusing to replace "
                         "it: set `output:` to a folder of its own, or move this one away")


class ForeignFiles(ForeignOutput):
    """Files of the user's in a stage folder, where the stage writes files of its own."""

    def __init__(self, folder: Path, names: list[str]):
        self.names = names
        PipeError.__init__(self, f"output folder: {folder} holds {_listing(names)}, which narmax-pipe did not write, "
                         "where this run writes files of its own; refusing to replace them: move them away, "
                         "or set `output:` to a folder of its own")


class OutputWriteError(PipeError):
    """The output folder could not be written (permissions, a full disk): the cache keeps the results."""

    def __init__(self, path: Path, exc: OSError):
        super().__init__(f"output folder: cannot write {exc.filename or path} ({exc.strerror or exc}); the "
                         "results are cached: fix the folder and run again, or set `output:` elsewhere")


def _listing(names: list[str]) -> str:
    shown = ", ".join(names[:SHOWN])
    return shown + (f" and {len(names) - SHOWN} more" if len(names) > SHOWN else "")


@dataclass(frozen=True)
class Owned:
    """What a stage folder's marker says: the entry it was linked from and the files that are ours."""

    key: str | None
    files: frozenset[str]


# -- where the output folder may be ------------------------------------------------------------
def check_place(out: Path, cache_root: Path) -> None:
    """Refuse an output folder that is the cache, lies inside it, or is not a folder."""
    o, c = Path(os.path.abspath(out)), Path(os.path.abspath(cache_root))
    with contextlib.suppress(OSError):
        o, c = o.resolve(), c.resolve()
    if o == c or c in o.parents:
        raise ConfigError([Problem(f"`output:` {out} is inside the cache folder {cache_root}: the cache's own "
                                   "folders would become stage folders; name a folder outside the cache")])
    _check_folder(out)


def _check_folder(out: Path) -> None:
    if os.path.lexists(out) and not out.is_dir():
        raise ForeignOutput(out, "it is a file, not a folder")


# -- what is ours ---------------------------------------------------------------------------------
def _files(folder: Path) -> set[str]:
    """Every non-folder under ``folder`` (symbolic links included, never followed) but the marker."""
    found: set[str] = set()

    def fail(exc: OSError) -> None:
        raise exc

    for root, dirs, names in os.walk(folder, onerror=fail):
        base = Path(root)
        links = [d for d in dirs if (base / d).is_symlink()]
        for name in [*names, *links]:
            rel = (base / name).relative_to(folder).as_posix()
            if rel != MARKER:
                found.add(rel)
    return found


def _read_marker(folder: Path) -> dict[str, Any] | None:
    try:
        marker = json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return marker if isinstance(marker, dict) else None


def owned(folder: Path, files_of: Callable[[str], Path] | None = None) -> Owned:
    """What of ``folder`` is ours; :class:`ForeignOutput` for a folder that is not ours at all.

    A missing or empty folder owns nothing and may be written. A marker of the
    first format (no ``files``) owns the files that are hard links to the
    files of its entry (``files_of(key)``), as that version linked them.
    """
    if not os.path.lexists(folder):
        return Owned(None, frozenset())
    if folder.is_symlink() or not folder.is_dir():
        raise ForeignOutput(folder, "it is a link or a file, not a folder")
    marker = _read_marker(folder)
    key = marker.get("key") if marker is not None and isinstance(marker.get("key"), str) else None
    listed = marker.get("files") if marker is not None else None
    if isinstance(listed, list):  # a list without inodes (never released): each file counts as the tool's
        listed = dict.fromkeys(f for f in listed if isinstance(f, str))
    if isinstance(listed, dict):
        recorded = _recorded(files_of(key)) if files_of and key else {}
        return Owned(key, frozenset(f for f in listed if isinstance(f, str) and _safe(f)
                                    and _still_ours(folder / f, listed[f], recorded.get(f"files/{f}"))))
    try:
        present = sorted(_files(folder))
    except OSError as exc:
        raise ForeignOutput(folder, f"it cannot be read: {exc.strerror or exc}") from exc
    if marker is None:
        if present:
            raise ForeignOutput(folder, f"it has no {MARKER} marker and holds {_listing(present)}")
        return Owned(None, frozenset())
    if key is None or files_of is None:
        return Owned(key, frozenset())
    return Owned(key, frozenset(rel for rel in present if _same_file(folder / rel, files_of(key) / rel)))


def _still_ours(path: Path, inode: Any, written: Any) -> bool:
    """Whether a listed file is still the one the tool wrote: absent, the same inode, or the same bytes.

    A file the user saved over it (a new inode with other bytes) is theirs now: it is neither
    replaced nor removed. Equal bytes (a copy of the folder, a restored backup) lose nothing
    when replaced, so they count as the tool's; they are compared with the size and content
    hash its entry's manifest recorded (``written``), which damage to the entry does not change.
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return True
    if not stat.S_ISREG(st.st_mode):
        return False
    if not isinstance(inode, int) or st.st_ino == inode:
        return True
    if not isinstance(written, dict) or st.st_size != written.get("size") or not isinstance(written.get("hash"), str):
        return False
    algorithm = written["hash"].partition(":")[0]
    try:
        return algorithm in integrity.ALGORITHMS and integrity.file_hash(path, algorithm) == written["hash"]
    except OSError:
        return False


def _recorded(entry_files: Path) -> dict[str, Any]:
    """What the manifest of the entry whose ``files/`` folder this is records of its files (path -> size, hash)."""
    try:
        content = json.loads((entry_files.parent / integrity.MANIFEST).read_text()).get("content")
    except (OSError, ValueError, AttributeError):
        return {}
    return content if isinstance(content, dict) else {}


def _safe(rel: str) -> bool:
    """A listed path that stays inside its folder (a hand-edited marker names nothing outside)."""
    parts = Path(rel).parts
    return bool(parts) and not Path(rel).is_absolute() and ".." not in parts and rel != MARKER


def _same_file(a: Path, b: Path) -> bool:
    try:
        sa, sb = os.lstat(a), os.stat(b)
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def _clashes(folder: Path, own: Owned, want: Iterable[str]) -> list[str]:
    """The user's paths that this stage's files ``want`` would replace or write through."""
    clashes: set[str] = set()
    folders: set[str] = set()
    for rel in want:
        mode = _lmode(folder / rel)
        if mode is not None and (rel not in own.files or not stat.S_ISREG(mode)):
            clashes.add(rel)
        for parent in Path(rel).parents:
            name = parent.as_posix()
            if name == "." or name in folders:
                continue
            folders.add(name)
            mode = _lmode(folder / parent)
            if mode is not None and not stat.S_ISDIR(mode):
                clashes.add(name)  # a file or a link where the stage needs a folder
    return sorted(clashes)


def _lmode(path: Path) -> int | None:
    """The mode of ``path`` itself (a link is not followed); None if there is nothing there."""
    try:
        return os.lstat(path).st_mode
    except FileNotFoundError:
        return None


def _linked(folder: Path, key: str, entry_files: Path, want: list[str]) -> bool:
    """Whether the folder already is entry ``key``'s: its marker lists exactly ``want``, each file a link to the
    entry's with the inode the marker recorded (a warm rerun's check: two stats a file, nothing walked)."""
    if folder.is_symlink():
        return False
    marker = _read_marker(folder)
    listed = marker.get("files") if marker is not None and marker.get("key") == key else None
    if not isinstance(listed, dict) or sorted(listed) != want:
        return False
    for rel in want:
        try:
            have, entry = os.lstat(folder / rel), os.stat(entry_files / rel)
        except OSError:
            return False
        if (have.st_dev, have.st_ino) != (entry.st_dev, entry.st_ino) or listed[rel] != have.st_ino:
            return False
    return True


def check(out: Path, stages: Iterable[str] | Mapping[str, Path],
          files_of: Callable[[str], Path] | None = None) -> None:
    """Refuse, before anything changes, a ``summary.json`` or a stage folder that is not ours.

    ``stages`` maps stage ids to the entry folders their files come from (the
    user's files where those would go are then refused too), or lists ids.
    """
    _check_folder(out)
    summary = out / SUMMARY
    if os.path.lexists(summary) and _summary_stages(out) is None:
        raise ForeignOutput(summary, "it is not a run summary")
    for sid in stages:
        if isinstance(stages, Mapping):
            want = _entry_files(stages[sid])
            if _linked(out / sid, stages[sid].parent.name, stages[sid], want):
                continue  # a warm rerun: the folder already holds exactly these files
        own = owned(out / sid, files_of)
        if isinstance(stages, Mapping):
            clashes = _clashes(out / sid, own, want)
            if clashes:
                raise ForeignFiles(out / sid, clashes)


def _summary_stages(out: Path) -> set[str] | None:
    """The stage ids of ``out/summary.json`` if it is a run summary, else None."""
    try:
        summary = json.loads((out / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or not summary.keys() >= SUMMARY_KEYS:
        return None
    return {s.get("id") for s in summary.get("stages", ()) if isinstance(s, dict)}


def _entry_files(entry_files: Path) -> list[str]:
    """The relative paths of the files of an entry's ``files/`` folder (no symbolic links: the cache writes none)."""
    found = []
    for root, _dirs, names in os.walk(entry_files):
        base = Path(root).relative_to(entry_files)
        found += [(base / n).as_posix() for n in names]
    return sorted(found)


# -- writing --------------------------------------------------------------------------------------
def link_stage(out: Path, stage_id: str, key: str, entry_files: Path,
               files_of: Callable[[str], Path] | None = None) -> None:
    """Make ``out/stage_id`` hold hard links (copies across file systems) to the files of ``entry_files``.

    Files of the stage's earlier runs that this one does not write are
    removed; the user's files stay where they are.
    """
    try:
        _link_stage(out, stage_id, key, entry_files, files_of)
    except OSError as exc:
        raise OutputWriteError(out / stage_id, exc) from exc


def _link_stage(out: Path, stage_id: str, key: str, entry_files: Path,
                files_of: Callable[[str], Path] | None) -> None:
    _check_folder(out)
    folder = out / stage_id
    want = _entry_files(entry_files)
    if _linked(folder, key, entry_files, want):
        return  # a rerun: the folder already holds exactly these files, and the marker says so
    own = owned(folder, files_of)
    clashes = _clashes(folder, own, want)
    if clashes:
        raise ForeignFiles(folder, clashes)
    out.mkdir(parents=True, exist_ok=True)
    if not os.path.lexists(folder):
        _create(folder, stage_id, key, entry_files, want)
        return
    _write_marker(folder, stage_id, key, sorted(own.files | set(want)), known=False)  # a kill from here orphans nothing
    for rel in want:
        if not _same_file(folder / rel, entry_files / rel):
            _place(entry_files / rel, folder / rel)
    for rel in sorted(own.files - set(want)):
        _remove(folder, rel)
    _write_marker(folder, stage_id, key, want)


def _create(folder: Path, stage_id: str, key: str, entry_files: Path, want: list[str]) -> None:
    """Build the stage folder aside, marker included, and rename it into place."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{stage_id[:40]}.", dir=folder.parent))
    try:
        for rel in want:
            _link(entry_files / rel, tmp / rel)
        _write_marker(tmp, stage_id, key, want)
        try:
            os.rename(tmp, folder)
        except OSError:  # a concurrent run of the same pipeline put its folder in first: keep theirs
            if _read_marker(folder) is None:
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # gone when it was renamed into place


def _link(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def _place(src: Path, dst: Path) -> None:
    """Link ``src`` under a temporary name beside ``dst``, then rename it over ``dst``."""
    tmp = dst.with_name(f".{dst.name[:40]}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        _link(src, tmp)
        os.replace(tmp, dst)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _remove(folder: Path, rel: str) -> None:
    """Remove a listed file, then the folders above it that it leaves empty (never a non-empty one)."""
    path = folder / rel
    if not _real_folders(folder, rel):
        return  # a folder on the way was replaced by a link or a file: never removed through
    with contextlib.suppress(FileNotFoundError):
        if path.is_dir() and not path.is_symlink():
            return  # listed as a file, now a folder: someone else's, left alone
        path.unlink()
    for parent in Path(rel).parents:
        if parent == Path("."):
            break
        try:
            (folder / parent).rmdir()
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOENT, errno.ENOTDIR):
                raise
            break


def _real_folders(folder: Path, rel: str) -> bool:
    """Whether every folder between ``folder`` and ``rel`` is a real folder (no link, no file)."""
    for parent in Path(rel).parents:
        if parent == Path("."):
            continue
        mode = _lmode(folder / parent)
        if mode is None or not stat.S_ISDIR(mode):
            return False
    return True


def _write_marker(folder: Path, stage_id: str, key: str, files: list[str], known: bool = True) -> None:
    """The marker: each file the stage wrote with its inode (None while the files are being replaced)."""
    listing = {rel: _inode(folder / rel) if known else None for rel in files}
    _write_atomic(folder, MARKER, json.dumps({"stage": stage_id, "key": key, "files": listing}) + "\n")


def _inode(path: Path) -> int | None:
    try:
        return os.lstat(path).st_ino
    except OSError:
        return None


def _write_atomic(folder: Path, name: str, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", dir=folder)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, folder / name)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def write_summary(out: Path, summary: dict[str, Any]) -> None:
    """Write ``out/summary.json`` atomically; refused over a file that is not a run summary."""
    check(out, [])
    try:
        out.mkdir(parents=True, exist_ok=True)
        _write_atomic(out, SUMMARY, json.dumps(summary, indent=1, default=str))
    except OSError as exc:
        raise OutputWriteError(out / SUMMARY, exc) from exc
