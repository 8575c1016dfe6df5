"""Where a project starts: the folder that relative cache and output paths are resolved against.

Apart from ``config.py`` so that commands that need only the project folder (``pipe runs``,
``pipe cache ls``) do not load the configuration machinery and the plugins behind it.
"""

from __future__ import annotations

from pathlib import Path

ROOT_MARKERS = ("pyproject.toml", ".git", "pipe.toml")


def marked_root(start: Path) -> Path | None:
    """The nearest folder at or above ``start`` holding a project marker, else None."""
    for folder in (start, *start.parents):
        if any((folder / m).exists() for m in ROOT_MARKERS):
            return folder
    return None


def project_root(start: Path) -> Path:
    """The nearest folder at or above ``start`` holding a project marker, else ``start``."""
    return marked_root(start) or start


def locations(doc: dict, name: str, root: Path, cache_dir: str | Path | None) -> tuple[Path, Path]:
    """The cache and output folders of a config ``doc``: given, or from the config, resolved against ``root``."""
    cache = Path(cache_dir) if cache_dir else None
    if cache is None:
        cache = Path(doc["cache"]) if isinstance(doc.get("cache"), str) else Path("datasets/cache")
        cache = cache if cache.is_absolute() else root / cache
    output = Path(doc["output"]) if isinstance(doc.get("output"), str) else Path("datasets/runs") / name
    return cache, output if output.is_absolute() else root / output
