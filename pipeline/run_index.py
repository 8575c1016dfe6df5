"""Which caches the runs started from a folder used, so ``pipe runs`` finds them from where the user stands.

A config's cache is resolved against its project root (the nearest folder at or above the config
holding ``pyproject.toml``, ``.git`` or ``pipe.toml``), else against the config's own folder. A user
who runs ``pipe run configs/mine.yaml`` from a folder that is no project therefore gets the results
in ``configs/datasets/``, while a bare ``pipe runs`` looks in ``./datasets/cache``. ``pipe run``
records here, per user, each cache it used from each folder (the folder ``pipe run`` was called
in, newest first); ``pipe runs`` without a config or ``--cache`` reads the record back.

The index is a convenience, never a source of truth: a cache that is gone is skipped, a record that
cannot be written or read is ignored, and two runs writing at once can at worst lose one entry
(each write replaces the file whole, so it is never half written).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

STATE_ENV = "PIPE_STATE_DIR"
INDEX_FILE = "caches.json"
MAX_FOLDERS = 200  # folders remembered (the least recently used go first)
MAX_CACHES = 10  # caches remembered per folder


def index_path() -> Path:
    """``$PIPE_STATE_DIR/caches.json``, else under ``$XDG_STATE_HOME/narmax-pipe`` (``~/.local/state``)."""
    folder = os.environ.get(STATE_ENV)
    if not folder:
        base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
        folder = str(Path(base) / "narmax-pipe")
    return Path(folder) / INDEX_FILE


def _read() -> dict[str, list[str]]:
    try:
        data = json.loads(index_path().read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {k: [c for c in v if isinstance(c, str)] for k, v in data.items() if isinstance(v, list)}


def remember(cwd: Path, cache: Path) -> None:
    """Record that a run started in ``cwd`` used ``cache`` (both made absolute); errors are ignored."""
    folder, used = str(Path(cwd).resolve()), str(Path(cache).resolve())
    data = _read()
    caches = [used, *[c for c in data.pop(folder, []) if c != used]][:MAX_CACHES]
    data[folder] = caches  # re-inserted last: the most recently used folder
    data = dict(list(data.items())[-MAX_FOLDERS:])
    path = index_path()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(data, indent=1), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)


def caches_used_from(cwd: Path, history_file: str) -> list[Path]:
    """The caches runs started in ``cwd`` used, newest first, that still hold a ``history_file``."""
    found = [Path(c) for c in _read().get(str(Path(cwd).resolve()), [])]
    return [c for c in found if (c / history_file).is_file()]


def shown_path(path: Path, cwd: Path) -> str:
    """``path`` as the user would type it from ``cwd``: relative below it, absolute elsewhere."""
    path, cwd = Path(path).resolve(), Path(cwd).resolve()
    return str(path.relative_to(cwd)) if path.is_relative_to(cwd) else str(path)


def history_roots(default: Path, cwd: Path, history_file: str) -> list[Path]:
    """Where ``pipe runs`` looks without a config or ``--cache``: ``default``, then the caches used from ``cwd``."""
    roots: list[Path] = [default]
    seen = {Path(default).resolve()}
    for cache in caches_used_from(cwd, history_file):
        if cache.resolve() not in seen:
            seen.add(cache.resolve())
            roots.append(cache)
    return roots


def root_holding(roots: list[Path], run_ids: list[str], holds) -> Path:
    """The first of ``roots`` for which ``holds(root, run_id)`` is true of every id, else the first root."""
    for root in roots:
        if all(holds(root, rid) for rid in run_ids):
            return root
    return roots[0]
