"""Export a stored table through the plugins' ``pipe_export_table`` hook (``pipe export``, ``Run.export``).

The engine only dispatches: the plugin that knows a table's kind decides
what a format means for it (the narmax plugin writes a model as a Python
module, JSON, LaTeX equations or a C header).
"""

from __future__ import annotations

from pipeline.errors import ConfigError
from pipeline.plugins import PluginManager
from pipeline.table import Table

#: the formats the built-in plugins know, for help texts; plugins may add others
KNOWN_FORMATS = ("python", "json", "latex", "c")


def export_table(pm: PluginManager, table: Table, format: str, ref: str = "") -> str | bytes:
    """The text (or bytes) a plugin renders ``table`` to in ``format``; ``ConfigError`` if none does."""
    result = pm.hook.pipe_export_table(table=table, format=format)
    if result is None:
        kind = table.meta.get("kind") or "plain"
        raise ConfigError(f"no plugin exports {ref or 'this table'} ({kind} table) as {format!r}; "
                          f"the built-in plugins export models as: {', '.join(KNOWN_FORMATS)}")
    return result
