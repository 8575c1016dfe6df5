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
