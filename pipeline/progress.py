"""Progress display for stages and the loops inside them; silent when not on a terminal."""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Callable, Iterator

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
)
from rich.progress import Progress as RichProgress


class Progress:
    def __init__(self, enabled: bool | None = None):
        if enabled is None:
            enabled = sys.stderr.isatty()
        self.enabled = enabled
        self._lock = threading.Lock()
        self._rich: RichProgress | None = None
        if enabled:
            self._rich = RichProgress(
                SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                TimeElapsedColumn(), console=Console(stderr=True), transient=True,
            )

    def __enter__(self) -> Progress:
        if self._rich:
            self._rich.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._rich:
            self._rich.stop()

    @contextlib.contextmanager
    def stage(self, stage_id: str, stage_type: str) -> Iterator[None]:
        with self.task(f"{stage_id} [dim]({stage_type})[/]", total=None):
            yield

    @contextlib.contextmanager
    def task(self, description: str, total: int | None) -> Iterator[Callable[[], None]]:
        if not self._rich:
            yield lambda: None
            return
        rich = self._rich
        with self._lock:
            task_id = rich.add_task(description, total=total)

        def advance() -> None:
            rich.advance(task_id)

        try:
            yield advance
        finally:
            with self._lock:
                rich.remove_task(task_id)
