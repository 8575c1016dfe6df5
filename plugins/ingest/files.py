"""Turn a user's ``path`` (a file, a folder or a glob) into the sorted list of files to read."""

from __future__ import annotations

import glob
import hashlib
from pathlib import Path

from plugins.errors import InputError


def resolve_paths(path: str, pattern: str) -> list[Path]:
    """Files named by ``path``: itself, the files under it matching ``pattern``, or a glob's matches.

    A folder is searched recursively (a rosbag2 recording is a folder holding
    ``*.mcap`` files beside a ``metadata.yaml``). The result is sorted so that
    runs are reproducible. Nothing matching is an ``InputError``.
    """
    p = Path(path).expanduser()
    if p.is_file():
        return [p]
    if p.is_dir():
        found = sorted(q for q in p.rglob(pattern) if q.is_file())
        if not found:
            raise InputError(f"no {pattern} files in this folder", source=str(p))
        return found
    found = sorted(Path(q) for q in glob.glob(str(p), recursive=True) if Path(q).is_file())
    if not found:
        hint = "" if any(c in path for c in "*?[") else " (no such file or folder)"
        raise InputError(f"no files match{hint}", source=path)
    return found


def episode_stems(files: list[Path]) -> list[str]:
    """A name per file for its episodes: the file stem, made unique when stems collide.

    Colliding stems (``run1/bag_0.mcap``, ``run2/bag_0.mcap``) get their path
    relative to the files' common folder, without the suffix.
    """
    stems = [f.stem for f in files]
    if len(set(stems)) == len(stems):
        return stems
    resolved = [f.resolve() for f in files]
    root = Path(*_common_parts([r.parent.parts for r in resolved]))
    return [str(r.relative_to(root).with_suffix("")) for r in resolved]


def _common_parts(parts: list[tuple[str, ...]]) -> tuple[str, ...]:
    common: list[str] = []
    for level in zip(*parts, strict=False):
        if len(set(level)) != 1:
            break
        common.append(level[0])
    return tuple(common)


def watch_root(path: str) -> Path:
    """The file or folder that holds everything ``path`` (a file, a folder or a glob) can name.

    For a glob, the folder before its first wildcard: files appearing there, or under it, change
    what the glob matches.
    """
    parts = Path(path).expanduser().parts
    wild = next((i for i, part in enumerate(parts) if any(c in part for c in "*?[")), len(parts))
    return Path(*parts[:wild]) if wild else Path(".")


def fingerprint_paths(path: str | None, pattern: str) -> str:
    """A digest of the files ``path`` names (path, size, mtime): the cache reruns ingest when they change."""
    if path is None:
        return ""
    h = hashlib.sha256()
    for f in resolve_paths(path, pattern):
        st = f.stat()
        h.update(f"{f.resolve()}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def read_files(ctx, files: list[Path], make_job, reader, prefix: str, on_error: str,
               check=None) -> tuple[list, list]:
    """Read every file on the run's executor, each into its own Arrow part in ``ctx.scratch_dir``.

    ``make_job(path, episode_stem, part_path)`` builds a picklable job for the module-level
    ``reader``, whose report has ``error``, ``source`` and ``where``; ``check(reports)`` may mark
    more of them failed (files that disagree with the others). Failed files raise a
    ``InputError`` with ``on_error: fail``, or are warned about and returned as skipped.
    Returns ``(read, skipped)`` reports, in file order.
    """
    scratch = Path(ctx.scratch_dir)
    scratch.mkdir(parents=True, exist_ok=True)
    jobs = [
        make_job(str(f), stem, str(scratch / f"{prefix}-{i:06d}.arrow"))
        for i, (f, stem) in enumerate(zip(files, episode_stems(files), strict=True))
    ]
    reports = ctx.map(reader, jobs, desc=f"ingest.{prefix}")
    if check is not None:
        check(reports)
    read, skipped = [], []
    for rep in reports:
        if rep.error is None:
            read.append(rep)
            continue
        if on_error == "fail":
            raise InputError(rep.error, source=rep.source, where=rep.where)
        skipped.append(rep)
        ctx.warn(f"skipped {rep.source}: {rep.where + ': ' if rep.where else ''}{rep.error}")
    return read, skipped
