"""Reading the run history's rows as values, and finding the rows that do not parse.

SQLite keeps a file whose bytes changed inside a row readable: ``{"runs.seed": 2]`` in
``overrides``, a ``pid`` of ``'abc'`` or a ``started`` that became a blob are all valid
records to SQLite. This module is the one judge of a row: :func:`run_fields` and
:func:`stage_fields` turn a row into plain values or raise :class:`BadRow` naming the column
and what is wrong, so readers skip that row (with a warning) instead of crashing on it.

Finding bad rows must be cheap, because every run looks for them (``History.heal``): parsing
every row in Python would cost a run time that grows with the history. :data:`SUSPECT_RUNS`
and :data:`SUSPECT_STAGES` are SQL filters, evaluated inside SQLite, that are *broader* than the
parsers: every row a parser refuses is selected (each check below has its SQL twin, and a
byte that is not ASCII anywhere selects a row, since ``json.dumps`` writes ASCII and bytes that
are not UTF-8 are never ASCII), while most selected rows are fine and are then confirmed, or
cleared, by the parsers (:func:`add_functions` registers the one Python function they call). ``tests/pipeline/test_history_heal.py`` holds the two to each other.
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Callable, Mapping
from typing import Any

MAX_TIME = 1e11  # seconds since 1970 (year 5138): beyond it a time is damage, and strftime fails
MAX_PID = 2**31  # os.kill raises OverflowError for larger numbers


class BadRow(ValueError):
    """A history row that does not parse; the message names the column and what is wrong."""


def decode_text(raw: bytes) -> str:
    """SQLite text as ``str`` (sqlite3's ``text_factory``): bytes that are not UTF-8 become lone
    surrogates, which :func:`run_fields` refuses, instead of failing the whole query."""
    return raw.decode("utf-8", "surrogateescape")


def _text(value: Any, nullable: bool = False) -> str | None:
    if value is None and nullable:
        return None
    if not isinstance(value, str):
        raise BadRow(f"expected text, got {_kind(value)}")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise BadRow("the text is not UTF-8") from None
    return value


def _number(value: Any, nullable: bool = False, bound: float = math.inf) -> float | None:
    if value is None and nullable:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise BadRow(f"expected a number, got {_kind(value)}")
    if not -bound < value < bound:
        raise BadRow(f"{value!r} is out of range")
    return value


def _integer(value: Any, low: int = 0, high: int = MAX_PID) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise BadRow(f"expected an integer, got {_kind(value)}")
    if not low <= value < high:
        raise BadRow(f"{value} is out of range")
    return value


def _json(kind: type) -> Callable[[Any], Any]:
    def parse(value: Any) -> Any:
        text = _text(value)
        try:
            parsed = json.loads(text)  # type: ignore[arg-type]
        except (ValueError, RecursionError) as exc:
            raise BadRow(f"not JSON ({type(exc).__name__}: {str(exc)[:80]})") from None
        if not isinstance(parsed, kind):
            raise BadRow(f"expected a JSON {'object' if kind is dict else 'list'}, got {type(parsed).__name__}")
        return parsed
    return parse


def _time(value: Any, nullable: bool = False) -> float | None:
    number = _number(value, nullable, MAX_TIME)
    if number is not None and number < 0:
        raise BadRow(f"{number!r} is not a time")
    return number


#: column -> parser, for the ``runs`` table
RUN_COLUMNS: dict[str, Callable[[Any], Any]] = {
    "id": _text, "pipeline": _text, "config": _text, "config_hash": _text, "overrides": _json(dict),
    "git_rev": lambda v: _text(v, nullable=True), "started": _time,
    "finished": lambda v: _time(v, nullable=True), "status": _text, "host": _text,
    "pid": _integer, "seconds": lambda v: _number(v, nullable=True), "error": lambda v: _text(v, nullable=True),
}
#: column -> (field name in a run's stage dict, parser), for the ``stages`` table
STAGE_COLUMNS: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "stage_id": ("id", _text), "type": ("type", _text), "status": ("status", _text),
    "seconds": ("seconds", lambda v: _number(v, nullable=True)), "key": ("key", lambda v: _text(v, nullable=True)),
    "rows": ("rows", _json(dict)), "metrics": ("metrics", _json(dict)), "warnings": ("warnings", _json(list)),
    "error": ("error", lambda v: _text(v, nullable=True)),
}


def _parse(row: Mapping[str, Any], columns: Mapping[str, Callable[[Any], Any]]) -> dict[str, Any]:
    out = {}
    for name, parse in columns.items():
        try:
            out[name] = parse(row[name])
        except BadRow as exc:
            raise BadRow(f"column {name!r}: {exc}") from None
    return out


def run_fields(row: Mapping[str, Any]) -> dict[str, Any]:
    """A ``runs`` row as the keyword arguments of a ``RunRecord``; :class:`BadRow` if it does not parse."""
    return _parse(row, RUN_COLUMNS)


def stage_fields(row: Mapping[str, Any]) -> dict[str, Any]:
    """A ``stages`` row as a run's stage dict (``id``, ``type``, ...); :class:`BadRow` if it does not parse."""
    _integer(row["position"], 0, 2**62)
    _text(row["run_id"])
    parsed = _parse(row, {column: parse for column, (_, parse) in STAGE_COLUMNS.items()})
    return {field: parsed[column] for column, (field, _) in STAGE_COLUMNS.items()}


def row_label(row: Mapping[str, Any], table: str = "runs") -> str:
    """How a message names a row: its run id when that is readable text, else its rowid."""
    rid = row["id"] if table == "runs" else row["run_id"]
    try:
        shown = repr(_text(rid)[:40])  # type: ignore[index]
    except BadRow:
        shown = f"#{row['rowid']}"
    return f"run {shown}" if table == "runs" else f"a stage of run {shown} (position {row['position']!r})"


def _kind(value: Any) -> str:
    if isinstance(value, bytes):
        return f"{len(value)} bytes"
    return "null" if value is None else f"{type(value).__name__} {str(value)[:40]!r}"


# -- the SQL twins: broader than the parsers ----------------------------------
# One conjunction per table: the types, then one test of all text columns joined as bytes (any
# byte that is not ASCII: JSON is written as ASCII, and text that is not UTF-8 is never ASCII;
# a Python function, 5x faster than SQLite's GLOB with a character class), then the JSON columns
# and the ranges. bench/bench_history.py measures it.
ASCII_FUNCTION = "pipe_history_is_ascii"


def add_functions(con: sqlite3.Connection) -> None:
    """Register what :data:`SUSPECT_RUNS` and :data:`SUSPECT_STAGES` call on ``con``."""
    con.create_function(ASCII_FUNCTION, 1, lambda b: isinstance(b, bytes) and b.isascii(), deterministic=True)


def _suspect(table: str, text: list[str], nullable_text: list[str], numbers: list[str], integers: list[str],
             json_columns: dict[str, str], ranges: list[str]) -> str:
    types = ([f"typeof({c}) = 'text'" for c in text] + [f"typeof({c}) IN ('text', 'null')" for c in nullable_text]
             + [f"typeof({c}) IN ('integer', 'real', 'null')" for c in numbers]
             + [f"typeof({c}) = 'integer'" for c in integers])
    joined = " || ".join([*text, *(f"coalesce({c}, '')" for c in nullable_text)])
    parsed = [f"json_valid({c}) AND substr({c}, 1, 1) = '{first}'" for c, first in json_columns.items()]
    ok = " AND ".join([*types, f"{ASCII_FUNCTION}(CAST({joined} AS BLOB))", *parsed, *ranges])
    return f"SELECT rowid, * FROM {table} WHERE NOT ({ok})"


#: rows of ``runs`` that may not parse (a superset of those :func:`run_fields` refuses)
SUSPECT_RUNS = _suspect(
    "runs", ["id", "pipeline", "config", "config_hash", "overrides", "status", "host"], ["git_rev", "error"],
    ["started", "finished", "seconds"], ["pid"], {"overrides": "{"},
    ["started IS NOT NULL", f"started > 0 AND started < {MAX_TIME:.0f}",
     f"(finished IS NULL OR (finished > 0 AND finished < {MAX_TIME:.0f}))",
     "(seconds IS NULL OR (seconds > -1e300 AND seconds < 1e300))", f"pid >= 0 AND pid < {MAX_PID}"])
#: rows of ``stages`` that may not parse (a superset of those :func:`stage_fields` refuses)
SUSPECT_STAGES = _suspect(
    "stages", ["run_id", "stage_id", "type", "status", "rows", "metrics", "warnings"], ["key", "error"],
    ["seconds"], ["position"], {"rows": "{", "metrics": "{", "warnings": "["},
    ["position >= 0", "(seconds IS NULL OR (seconds > -1e300 AND seconds < 1e300))"])


__all__ = ["ASCII_FUNCTION", "BadRow", "add_functions", "RUN_COLUMNS", "STAGE_COLUMNS", "SUSPECT_RUNS", "SUSPECT_STAGES", "decode_text",
           "row_label", "run_fields", "stage_fields"]
