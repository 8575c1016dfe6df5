"""``pipe runs``: the run history as tables, one run, or the difference of two runs."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table as RichTable

from pipeline.errors import ConfigError
from pipeline.history import History, RunRecord, diff_runs

STATUS_STYLE = {"ok": "[green]ok[/]", "failed": "[red]failed[/]", "interrupted": "[magenta]interrupted[/]",
                "running": "[yellow]running[/]"}


def _when(t: float | None) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t)) if t else "-"


def _warn_skipped(history: History) -> None:
    """The rows the history skipped (they do not parse), on stderr: the listing itself stays usable."""
    err = Console(stderr=True)
    if not err.is_terminal:
        err.width = 100_000  # piped: whole lines, as the tables on stdout (pipeline/cli.py fit_width)
    for problem in history.problems:
        err.print(f"[yellow]warning[/] {escape(problem)}", highlight=False, soft_wrap=True)


def _get(history: History, run_id: str) -> RunRecord:
    try:
        return history.get(run_id)
    except KeyError as exc:
        raise ConfigError(f"no run {exc.args[0]} in {history.path}; 'pipe runs' lists them") from None


def list_command(root: Path, pipeline: str | None, limit: int, as_json: bool, out: Console) -> None:
    history = History(root)
    records = history.runs(pipeline, limit=limit)
    _warn_skipped(history)
    if as_json:
        print(json.dumps([r.as_dict() for r in records], indent=1, default=str))
        return
    table = RichTable(title=f"runs in {root}" + (f" of {pipeline}" if pipeline else ""))
    table.add_column("run", no_wrap=True, min_width=len(records[0].id) if records else None)  # pasteable whole
    for name in ("pipeline", "started", "status", "seconds", "overrides", "git"):
        table.add_column(name)
    for r in records:
        table.add_row(r.id, r.pipeline, _when(r.started), STATUS_STYLE.get(r.status, r.status),
                      "-" if r.seconds is None else f"{r.seconds:.2f}",
                      ", ".join(f"{k}={v}" for k, v in r.overrides.items()), r.git_rev or "-")
    out.print(table)


def show_command(root: Path, run_id: str, as_json: bool, out: Console) -> None:
    history = History(root)
    r = _get(history, run_id)
    _warn_skipped(history)
    if as_json:
        print(json.dumps(r.as_dict(), indent=1, default=str))
        return
    out.print(f"[bold]run {r.id}[/]  {r.pipeline}  {STATUS_STYLE.get(r.status, r.status)}", highlight=False)
    out.print(f"config {r.config} (sha256 {r.config_hash}), git {r.git_rev or '-'}, started {_when(r.started)}, "
              f"{'-' if r.seconds is None else f'{r.seconds:.2f} s'}", highlight=False)
    if r.overrides:
        out.print("overrides: " + ", ".join(f"{k}={v}" for k, v in r.overrides.items()), highlight=False)
    if r.error:
        out.print(f"[red]error[/] {r.error}", highlight=False)
    table = RichTable("stage", "type", "status", "seconds", "key", "rows", "metrics")
    for s in r.stages:
        table.add_row(s["id"], s["type"], s["status"], "-" if s["seconds"] is None else f"{s['seconds']:.2f}",
                      (s["key"] or "")[:12], ", ".join(f"{k}={v}" for k, v in s["rows"].items()),
                      _metrics(s["metrics"]))
    out.print(table)


def diff_command(root: Path, a: str, b: str, as_json: bool, out: Console) -> None:
    history = History(root)
    d = diff_runs(_get(history, a), _get(history, b))
    _warn_skipped(history)
    if as_json:
        print(json.dumps(d, indent=1, default=str))
        return
    out.print(f"[bold]{escape(d['a'])} -> {escape(d['b'])}[/]", highlight=False)
    for name, pair in d["config"].items():
        out.print(f"  {name}: {_change(pair)}", highlight=False, markup=False)
    for name, pair in d["overrides"].items():
        out.print(f"  override {name}: {_change(pair)}", highlight=False, markup=False)
    if not d["stages"]:
        out.print("  no stage changed (same keys, rows and metrics)")
    for sid, change in d["stages"].items():
        parts = [f"{name}: {_change(pair)}" for name, pair in change.items() if name != "metrics"]
        parts += [f"{m}: {_change(pair)}" for m, pair in (change.get("metrics") or {}).items()]
        out.print(f"  [bold]{escape(str(sid))}[/]  " + escape("; ".join(parts)), highlight=False)


def _change(pair: Any) -> str:
    """``old -> new`` of a ``[old, new]`` pair, whatever the values are (lists, mappings, None)."""
    old, new = pair if isinstance(pair, list | tuple) and len(pair) == 2 else (None, pair)
    return f"{_short(old)} -> {_short(new)}"


def _short(value: Any) -> str:
    if isinstance(value, str):
        return value[:12] if len(value) == 32 else value
    return json.dumps(value, default=str) if isinstance(value, dict | list) else str(value)


def _metrics(metrics: dict[str, Any], most: int = 4) -> str:
    items = list(metrics.items())
    shown = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in items[:most])
    return shown + (f", +{len(items) - most}" if len(items) > most else "")
