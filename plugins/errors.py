"""The one exception type plugin libraries raise for unusable input.

Library modules (the code under ``plugins/<name>/`` other than ``plugin.py`` and
``stages.py``) import neither the engine nor pluggy, so they cannot raise
``pipeline.DataError``. They raise :class:`InputError` instead, with the same
``source`` (file or table) and ``where`` (place inside it); each plugin's
``stages.py`` declares ``@data_errors(InputError)`` on its stage functions, and
the engine reports the error as a ``DataError`` naming the stage.
"""

from __future__ import annotations


class InputError(ValueError):
    """Input data is unusable: a corrupt file, a missing column, NaN where none may be.

    ``source`` names the file (or table) and ``where`` the place inside it (a
    byte offset, a message index, a row), so the user can find it.
    """

    def __init__(self, message: str, *, source: str | None = None, where: str | None = None):
        self.source = source
        self.where = where
        self.detail = message
        parts = [p for p in (source, where) if p]
        super().__init__((", ".join(parts) + ": " if parts else "") + message)

    def __reduce__(self):  # keep source/where when raised in a worker process
        return (_rebuild, (self.detail, self.source, self.where))


def _rebuild(message: str, source: str | None, where: str | None) -> InputError:
    return InputError(message, source=source, where=where)


__all__ = ["InputError"]
