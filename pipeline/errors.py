"""One exception family for everything a user can get wrong or run into.

Only the CLI turns these into a one-line ``Error: ...`` and an exit code
(2 for configuration problems, 1 for failures while running); everything else
raises them with enough context to act on: the file, the place and the stage.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


class PipeError(Exception):
    """Base of every error narmax-pipe reports to users."""

    exit_code = 1


@dataclass(frozen=True)
class Problem:
    """One configuration problem, located in its file."""

    message: str
    file: str | None = None
    line: int | None = None  # 1-based
    column: int | None = None  # 1-based
    stage: str | None = None

    def __str__(self) -> str:
        where = self.file or "<config>"
        if self.line is not None:
            where += f":{self.line}"
            if self.column is not None:
                where += f":{self.column}"
        stage = f" [stage {self.stage!r}]" if self.stage else ""
        return f"{where}:{stage} {self.message}"


class ConfigError(PipeError):
    """A pipeline configuration is invalid. Carries every problem found, not just the first."""

    exit_code = 2

    def __init__(self, problems: list[Problem] | Problem | str):
        if isinstance(problems, str):
            problems = [Problem(problems)]
        elif isinstance(problems, Problem):
            problems = [problems]
        self.problems = list(problems)
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in the pipeline configuration"
        super().__init__(head + ":\n" + "\n".join(f"  {p}" for p in self.problems))


class DataError(PipeError):
    """Input data is unusable: a corrupt or truncated file, a missing column, NaN where none may be.

    ``source`` names the file (or table) and ``where`` the place inside it
    (a byte offset, a message index, a row), so the user can find it.
    """

    def __init__(self, message: str, *, source: str | None = None, where: str | None = None):
        self.source = source
        self.where = where
        self.detail = message
        parts = [p for p in (source, where) if p]
        prefix = ": ".join([", ".join(parts)]) + ": " if parts else ""
        super().__init__(prefix + message)

    def __reduce__(self):  # keep source/where when raised in a worker process
        return (_rebuild_data_error, (self.detail, self.source, self.where))


def _rebuild_data_error(message: str, source: str | None, where: str | None) -> DataError:
    return DataError(message, source=source, where=where)


class StageError(PipeError):
    """A stage failed while running; wraps the original error with the stage named once.

    A ``PipeError`` cause (a ``DataError`` naming file and place) is shown as
    its message; any other exception, a bug in a plugin, also with its type
    (``stage 'terms' (narmax.regressors) failed: KeyError: 'col'``), since a
    bare ``'col'`` says nothing.
    """

    def __init__(self, stage_id: str, stage_type: str, cause: BaseException):
        self.stage_id = stage_id
        self.stage_type = stage_type
        self.cause = cause
        what = str(cause) if isinstance(cause, PipeError) else f"{type(cause).__name__}: {cause}"
        super().__init__(f"stage {stage_id!r} ({stage_type}) failed: {what}")


def data_errors(*types: type[BaseException]) -> Callable[[F], F]:
    """Decorate a stage function so that library exceptions of ``types`` surface as :class:`DataError`.

    Plugin libraries do not import the engine, so they raise their own error
    type for bad input; the stage adapter declares it here once instead of
    wrapping every call. ``source`` and ``where`` attributes, when the
    exception has them, are kept.
    """

    def wrap(fn: F) -> F:
        @functools.wraps(fn)
        def stage(*args: Any, **kwargs: Any) -> Any:
            try:
                return fn(*args, **kwargs)
            except types as exc:
                raise DataError(
                    getattr(exc, "detail", None) or str(exc),
                    source=getattr(exc, "source", None),
                    where=getattr(exc, "where", None),
                ) from exc

        return stage  # type: ignore[return-value]

    return wrap
