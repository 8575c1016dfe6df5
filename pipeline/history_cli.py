"""``pipe runs``: the run history as tables, one run, or the difference of two runs."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table as RichTable

from pipeline.errors import ConfigError
from pipeline.history import History, RunRecord, diff_runs

STATUS_STYLE = {"ok": "[green]ok[/]", "failed": "[red]failed[/]", "interrupted": "[magenta]interrupted[/]",
                "running": "[yellow]running[/]"}


def _when(t: float | None) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t)) if t else "-"


def _get(history: History, run_id: str) -> RunRecord:
    try:
        return history.get(run_id)
    except KeyError as exc:
        raise ConfigError(f"no run {exc.args[0]} in {history.path}; 'pipe runs' lists them") from None


def list_command(root: Path, pipeline: str | None, limit: int, as_json: bool, out: Console) -> None:
    records = History(root).runs(pipeline, limit=limit)
    if as_json:
        print(json.dumps([r.as_dict() for r in records], indent=1, default=str))
        return
    table = RichTable("run", "pipeline", "started", "status", "seconds", "overrides", "git",
                      title=f"runs in {root}" + (f" of {pipeline}" if pipeline else ""))
    for r in records:
        table.add_row(r.id, r.pipeline, _when(r.started), STATUS_STYLE.get(r.status, r.status),
                      "-" if r.seconds is None else f"{r.seconds:.2f}",
                      ", ".join(f"{k}={v}" for k, v in r.overrides.items()), r.git_rev or "-")
    out.print(table)


def show_command(root: Path, args: list[str], as_json: bool, out: Console) -> None:
    r = _get(History(root), args[0])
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


def diff_command(root: Path, args: list[str], as_json: bool, out: Console) -> None:
    history = History(root)
    d = diff_runs(_get(history, args[0]), _get(history, args[1]))
    if as_json:
        print(json.dumps(d, indent=1, default=str))
        return
    out.print(f"[bold]{d['a']} -> {d['b']}[/]", highlight=False)
    for k, (x, y) in {**d["config"], **{f"override {k}": v for k, v in d["overrides"].items()}}.items():
        out.print(f"  {k}: {x} -> {y}", highlight=False)
    if not d["stages"]:
        out.print("  no stage changed (same keys, rows and metrics)")
    for sid, change in d["stages"].items():
        parts = [f"{name}: {_short(x)} -> {_short(y)}" for name, (x, y) in change.items() if name != "metrics"]
        parts += [f"{m}: {x} -> {y}" for m, (x, y) in change.get("metrics", {}).items()]
        out.print(f"  [bold]{sid}[/]  " + "; ".join(parts), highlight=False)


def _short(value: Any) -> str:
    return value[:12] if isinstance(value, str) and len(value) == 32 else str(value)


def _metrics(metrics: dict[str, Any], most: int = 4) -> str:
    items = list(metrics.items())
    shown = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in items[:most])
    return shown + (f", +{len(items) - most}" if len(items) > most else "")
