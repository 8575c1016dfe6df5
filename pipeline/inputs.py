"""Content hashes of the files a stage reads from outside the cache (logs named by an ingest's ``path``).

A stage's cache key covers those files by their fingerprint (path, size, mtime: a stat, no read),
as ``make`` and Python's bytecode cache do. An edit that keeps the size and restores the mtime
(``touch -r``, some sync tools, an editor that preserves times) is then not seen.

On request (``pipe run --rehash``, or ``inputs: hash`` in the config for every run) the engine
hashes the content of those files (XXH3-128, what entries are hashed with) when the run is
planned, and reruns a cached stage whose entry recorded another digest, or none (an entry
written without the request), and everything downstream of it. When such a stage runs on
request, the digest of its files, taken before the stage reads them, is recorded in the
entry's manifest as :data:`FIELD`. The rerun replaces the entry under the same key, so later
runs without ``--rehash`` serve the fresh result. Without the request nothing is read: the
files are read once more only when asked.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pipeline.errors import DataError, PipeError
from pipeline.integrity import file_hash

FIELD = "inputs_content"  # the manifest's record of the digest
MODES = ("stat", "hash")  # a config's ``inputs:``: key by fingerprint only, or also check content each run


def digest(files: Iterable[Any]) -> str:
    """One digest of the content of ``files``: each one's resolved path and content hash, in path order."""
    h = hashlib.sha256()
    for path in sorted({Path(f).resolve() for f in files}):
        try:
            h.update(f"{path}\0{file_hash(path)}\n".encode())
        except OSError as exc:
            raise DataError(f"cannot read an input file to hash its content: {exc.strerror or exc}",
                            source=str(path)) from exc
    return h.hexdigest()


def of_stage(spec: Any, params: Any) -> str | None:
    """The content digest of the files stage ``spec`` reads with ``params``; None if it declares none or they
    cannot be listed (the stage then runs and reports that itself)."""
    if getattr(spec, "input_files", None) is None:
        return None
    try:
        return digest(spec.input_files(params))
    except PipeError:
        return None


def changed(recorded: Any, current: str | None) -> str | None:
    """Why an entry must be rebuilt under ``--rehash``: its inputs' content differs or was never recorded."""
    if current is None:
        return None
    if not isinstance(recorded, str):
        return "its entry records no content hash of its input files (written without --rehash)"
    if recorded != current:
        return "its input files' content differs from what its entry was built from (same size and mtime)"
    return None
