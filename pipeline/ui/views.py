"""What the web view shows, gathered from configs, the cache and the run history (no HTTP here).

Everything is read-only: pipelines are loaded and planned (keys and cache
status), cache entries are read, nothing runs and nothing is written except
the history's own bookkeeping of interrupted runs.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import quote

import polars as pl

from pipeline.cache import Cache, DamagedEntry, damage_message
from pipeline.config import Pipeline, load_pipeline
from pipeline.errors import ConfigError, DataError, PipeError
from pipeline.history import History, HistoryError, RunRecord
from pipeline.plugins import PluginManager, get_plugin_manager
from pipeline.runner import Runner
from pipeline.ui.svg import dag_svg, line_plot
from pipeline.yamlpos import load_yaml, read_config

KEY = re.compile(r"[0-9a-f]{32}")
RUN_ID = re.compile(r"[0-9a-f-]{1,64}")  # a run id or a prefix of one (20261215-132701-a3f9)
HEAD_ROWS = 10
IMAGE_SUFFIXES = (".png", ".svg", ".jpg", ".jpeg", ".gif")
MAX_COMPARE = 50  # runs on one compare page: a table and a plot a reader can take in, and a bounded request


class NotFound(LookupError):
    """A pipeline, stage, run or file the view does not have."""


class BadRequest(ValueError):
    """A request the view refuses as asked (too many runs to compare)."""


class Damaged(LookupError):
    """A cache entry whose files do not match its manifest: shown as damaged, never served."""


def _recent_runs(p: Pipeline, limit: int | None = None) -> tuple[list[RunRecord], str | None]:
    """The pipeline's runs and None; or no runs and why (a damaged or unreadable history); or the
    runs that parse and which rows were skipped."""
    history = History(p.cache_dir)
    try:
        runs = history.runs(p.name, limit=limit)
    except HistoryError as exc:
        return [], str(exc)
    return runs, "; ".join(history.problems) or None


@dataclass
class Workspace:
    """The configs a ``pipe ui`` serves, loaded afresh on every request (edits show on reload).

    The plugin manager (which imports every plugin, a second or more) is made on first use, so the
    server answers at once; the index reads the configs' YAML only and validates nothing.
    """

    configs: Sequence[Path]
    manager: PluginManager | None = None

    def __post_init__(self) -> None:
        self.configs = [Path(c).resolve() for c in self.configs]
        self._lock = threading.Lock()
        # loading a config with `plugins:` registers them in the shared manager (check, then register):
        # requests run in threads, so such loads take turns; the others run at once
        self._load_lock = threading.Lock()

    def _load(self, path: Path) -> Pipeline:
        manager = self.pm
        try:
            registers = b"plugins" in read_config(path)  # a key, or a word in a comment: then take turns too
        except ConfigError:
            registers = False  # load_pipeline reports the unreadable file
        if not registers:
            return load_pipeline(path, manager)
        with self._load_lock:
            return load_pipeline(path, manager)

    @property
    def pm(self) -> PluginManager:
        with self._lock:  # one import of the plugins, however many requests come first
            if self.manager is None:
                self.manager = get_plugin_manager()
            return self.manager

    def pipelines(self) -> list[dict[str, Any]]:
        """Name, description and stage count of every config, from its YAML alone (errors show on its page)."""
        out = []
        for path in self.configs:
            try:
                doc = load_yaml(read_config(path), str(path))[0]
                if not isinstance(doc, dict):
                    raise ConfigError(f"{path}: not a mapping")
                stages = doc.get("stages") if isinstance(doc.get("stages"), list) else []
                out.append({"name": str(doc.get("name") or path.stem), "path": str(path), "stages": len(stages),
                            "description": str(doc.get("description") or ""), "error": None})
            except (PipeError, OSError) as exc:
                out.append({"name": path.stem, "path": str(path), "stages": 0, "description": "", "error": str(exc)})
        return out

    def load(self, name: str) -> Pipeline:
        """The pipeline named ``name``; the configs whose YAML says that name are tried first (one load, not all)."""
        named = {c["path"] for c in self.pipelines() if c["name"] == name}
        for path in sorted(self.configs, key=lambda c: str(c) not in named):
            try:
                p = self._load(path)
            except PipeError:
                continue
            if p.name == name:
                return p
        raise NotFound(f"no pipeline named {name!r}")

    def caches(self) -> list[Path]:
        roots = []
        for path in self.configs:
            try:
                roots.append(self._load(path).cache_dir.resolve())
            except PipeError:
                continue
        return list(dict.fromkeys(roots))


def plan_status(ws: Workspace, p: Pipeline) -> dict[str, dict[str, Any]]:
    """Each stage's key and whether its entry is cached (what ``pipe run --dry-run`` would say)."""
    plan = Runner(p, ws.pm, record=False).plan()
    return {s.stage_id: {"key": s.key, "status": s.action, "type": s.stage_type} for s in plan}


def pipeline_view(ws: Workspace, name: str) -> dict[str, Any]:
    p = ws.load(name)
    status = plan_status(ws, p)
    upstream = {sid: p.stages[sid].upstream for sid in p.order}
    svg = dag_svg(p.order, upstream, {s: p.stages[s].type for s in p.order},
                  {s: v["status"] for s, v in status.items()}, {s: f"/p/{quote(name, safe='')}/stage/{quote(s, safe='')}" for s in p.order})
    report = _report_stage(p, status)
    runs, runs_error = _recent_runs(p, limit=10)
    return {"pipeline": p, "status": status, "dag": svg, "runs": runs, "runs_error": runs_error,
            "report": report is not None}


def stage_view(ws: Workspace, name: str, sid: str) -> dict[str, Any]:
    p = ws.load(name)
    if sid not in p.stages:
        raise NotFound(f"pipeline {name!r} has no stage {sid!r}")
    node = p.stages[sid]
    st = plan_status(ws, p)[sid]
    cache = Cache(p.cache_dir)
    view: dict[str, Any] = {
        "pipeline": p, "node": node, "key": st["key"], "status": st["status"],
        "params": node.params.model_dump(mode="json"),
        "inputs": {n: [(r.stage, str(r)) for r in (b if isinstance(b, list) else [b])] for n, b in node.inputs.items()},
        "outputs": [], "manifest": None, "figures": [], "equations": [], "damage": None,
    }
    if not cache.has(st["key"]):
        return view
    try:
        _fill_entry(ws, cache, st["key"], view)
    except DataError as exc:  # damaged or unreadable: say so (the next run rebuilds it), show nothing of it
        view.update(outputs=[], equations=[], figures=[], damage=str(exc))
    return view


def _fill_entry(ws: Workspace, cache: Cache, key: str, view: dict[str, Any]) -> None:
    """The entry's manifest, each output's schema and head, its equations and figures (all verified)."""
    entry = cache.entry(key)
    problems = cache.verify(key)
    if problems:
        raise DamagedEntry(cache, key, problems)
    view["manifest"] = entry.manifest
    for out in entry.manifest.get("outputs", []):
        table = cache.load(key, out, verify=False)  # verified whole just above
        df = table.df if isinstance(table.df, pl.DataFrame) else table.df.collect()
        view["outputs"].append({
            "name": out, "rows": df.height, "schema": [(c, str(t)) for c, t in df.schema.items()],
            "head": [[_cell(v) for v in row] for row in df.head(HEAD_ROWS).iter_rows()], "columns": df.columns,
        })
        shown = ws.pm.hook.pipe_format_table(table=table)
        if shown:
            view["equations"].append({"output": out, "text": shown})
    files_dir = entry.dir / "files"
    if files_dir.is_dir() and not files_dir.is_symlink():
        view["figures"] = [f.relative_to(files_dir).as_posix() for f in sorted(files_dir.rglob("*"))
                           if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES]


def runs_view(ws: Workspace, name: str) -> dict[str, Any]:
    p = ws.load(name)
    runs, runs_error = _recent_runs(p)
    return {"pipeline": p, "runs": runs, "runs_error": runs_error}


def run_view(ws: Workspace, run_id: str) -> dict[str, Any]:
    """One run, looked up in every cache of the workspace (a damaged history there raises HistoryError),
    and the stage rows of it that were skipped because they do not parse."""
    if not RUN_ID.fullmatch(run_id):
        raise NotFound(f"no run {run_id[:40]!r}" + ("…" if len(run_id) > 40 else ""))
    for root in ws.caches():
        history = History(root)
        try:
            return {"run": history.get(run_id), "skipped": "; ".join(history.problems) or None}
        except KeyError:
            continue
    raise NotFound(f"no run {run_id!r}")


def default_metric(numeric: Sequence[str], values: dict[str, dict[str, Any]]) -> str | None:
    """The metric the compare plot shows first: a measurement that differs between the runs.

    Stage metrics are counts (``log.files_read``, ``terms.rows``: ints) or measurements
    (errors, fits, shares: floats); a plot of a count that is the same in every run says
    nothing. In order: the first float metric whose values differ between the runs, the first
    float metric, the first metric whose values differ, the first numeric metric (timings,
    ``*.seconds``, only when nothing else is numeric).
    """
    def varies(n: str) -> bool:
        return len({v for v in values[n].values()}) > 1

    def is_float(n: str) -> bool:
        return any(isinstance(v, float) for v in values[n].values())

    timed = [n for n in numeric if not n.endswith(".seconds")] or list(numeric)
    for rule in (lambda n: is_float(n) and varies(n), is_float, varies, lambda n: True):
        found = next((n for n in timed if rule(n)), None)
        if found:
            return found
    return None


def compare_view(ws: Workspace, name: str, ids: Sequence[str], metric: str | None) -> dict[str, Any]:
    """The chosen runs side by side: every stage metric as a table row, one chosen metric as a plot."""
    p = ws.load(name)
    ids = list(dict.fromkeys(ids))
    if len(ids) > MAX_COMPARE:
        raise BadRequest(f"at most {MAX_COMPARE} runs can be compared at once, got {len(ids)}")
    history = History(p.cache_dir)
    runs = []
    for rid in ids:
        if not RUN_ID.fullmatch(rid):
            raise NotFound(f"no run {rid[:40]!r} of {name!r}")
        try:
            runs.append(history.get(rid))
        except KeyError:
            raise NotFound(f"no run {rid!r} of {name!r}") from None
    runs.sort(key=lambda r: r.started)
    names: list[str] = []
    values: dict[str, dict[str, Any]] = {}
    for r in runs:
        for s in r.stages:
            for m, v in (s["metrics"] or {}).items():
                full = f"{s['id']}.{m}"
                if full not in values:
                    names.append(full)
                    values[full] = {}
                values[full][r.id] = v
            values.setdefault(f"{s['id']}.seconds", {})[r.id] = s["seconds"]
    numeric = [n for n in names if all(isinstance(v, int | float) for v in values[n].values())]
    metric = metric if metric in values else default_metric(numeric, values)
    plot = ""
    if metric:
        ys = [values[metric].get(r.id) for r in runs]
        plot = line_plot([r.id for r in runs], {metric: [v if isinstance(v, int | float) else None for v in ys]},
                         f"{metric} across runs")
    rows = [(n, [_cell(values[n].get(r.id)) for r in runs]) for n in names]
    return {"pipeline": p, "runs": runs, "rows": rows, "metric": metric, "numeric": numeric, "plot": plot}


def report_view(ws: Workspace, name: str) -> dict[str, Any]:
    """The pipeline's Markdown report as HTML, with its figures served from its cache entry."""
    from markdown_it import MarkdownIt

    p = ws.load(name)
    status = plan_status(ws, p)
    found = _report_stage(p, status)
    if found is None:  # the header links every pipeline's report: say why there is none, never a 404
        return {"pipeline": p, "missing": _no_report_reason(p)}
    sid, key = found
    cache = Cache(p.cache_dir)
    problems = cache.verify(key)  # the whole entry: the report and the figures it shows
    if problems:
        raise Damaged(damage_message(cache.describe(key), problems) + "; the next 'pipe run' rebuilds it")
    text = (_entry_files(cache, key) / "report.md").read_text()
    html = MarkdownIt("commonmark", {"html": False}).enable("table").render(text)
    runs, _ = _recent_runs(p, limit=1)
    return {"pipeline": p, "stage": sid, "key": key, "html": html, "run": runs[0] if runs else None}


def _no_report_reason(p: Pipeline) -> str:
    """Why pipeline ``p`` shows no report: it has no report stage, or the stage has not run yet."""
    stages = [sid for sid in p.order if p.stages[sid].type == "report.markdown"]
    if not stages:
        return (f"pipeline {p.name!r} has no report stage: a report.markdown stage in its config writes one "
                "(see 'pipe stages report.markdown')")
    return f"the report stage {stages[-1]!r} of {p.name!r} has not run for the current config: 'pipe run' writes it"


def _report_stage(p: Pipeline, status: dict[str, dict[str, Any]]) -> tuple[str, str] | None:
    cache = Cache(p.cache_dir)
    for sid in reversed(p.order):
        if p.stages[sid].type == "report.markdown":
            key = status[sid]["key"]
            if cache.has(key) and (cache.entry_dir(key) / "files" / "report.md").is_file():
                return sid, key
    return None


def _entry_files(cache: Cache, key: str) -> Path:
    """Entry ``key``'s ``files`` folder, NotFound when a folder on the way from the cache root is a link.

    The cache root itself may be a link (a cache on another disk); below it the tool writes only
    real folders, so a link there (``ln -s /etc <entry>/files``) is someone else's doing and is refused.
    """
    folder = cache.root
    for part in ("objects", key[:2], key, "files"):
        folder = folder / part
        if folder.is_symlink():
            raise NotFound(f"entry {key} has a symbolic link at {part!r}: not served")
    return folder


def resolve_file(ws: Workspace, key: str, relpath: str) -> Path:
    """A file a stage stored in a cache entry, verified against its manifest.

    Anything else (other folders, ``..``, a symbolic link anywhere below the cache root) is NotFound;
    a file whose content hash does not match is :class:`Damaged`.
    """
    if not KEY.fullmatch(key):
        raise NotFound("not a cache key")
    parts = PurePosixPath(relpath).parts
    if not parts or any(part in ("..", ".") for part in parts) or relpath.startswith("/"):
        raise NotFound(f"no file {relpath!r} in entry {key}")
    for root in ws.caches():
        cache = Cache(root)
        base = _entry_files(cache, key)
        if not base.is_dir():
            continue
        target = base
        for part in parts:
            target = target / part
            if target.is_symlink():
                raise NotFound(f"no file {relpath!r} in entry {key}")
        if not target.is_file() or not target.resolve().is_relative_to(base.resolve()):
            continue
        problems = cache.verify(key, only={"files/" + "/".join(parts)}.__contains__)
        if problems:
            raise Damaged(damage_message(cache.describe(key), problems))
        return target
    raise NotFound(f"no file {relpath!r} in entry {key}")


def _cell(value: Any) -> str:
    if isinstance(value, list):
        inner = ", ".join(_cell(v) for v in value[:6])
        return f"[{inner}{', …' if len(value) > 6 else ''}] ({len(value)})"
    if isinstance(value, float):
        return f"{value:.6g}"
    text = "" if value is None else str(value)
    return text if len(text) <= 120 else text[:117] + "…"
