"""The ``pipe`` command: run pipelines, inspect stages, plugins, cached outputs and the cache.

Only this module turns ``PipeError`` into ``Error: ...`` and an exit code:
2 for invalid configurations, 1 for failures while running. ``--verbose``
adds the traceback.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
import traceback
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table as RichTable
from typer.core import TyperGroup

from pipeline.errors import ConfigError, DataError, PipeError
from pipeline.project import project_root

# Everything else of the engine (and with it pydantic, polars, pyarrow and the plugins) is
# imported inside the commands that need it, so that `pipe --help` and `pipe runs` start in a
# fraction of the time a pipeline takes to load (bench/bench_pipeline.py measures both).

VERBOSE_FLAGS = ("--verbose", "-v")


class PipeGroup(TyperGroup):
    """The top-level group: ``--verbose`` is accepted anywhere before ``--`` (``pipe run X --verbose``)."""

    def parse_args(self, ctx, args: list[str]) -> list[str]:
        end = args.index("--") if "--" in args else len(args)
        head, tail = args[:end], args[end:]
        flags = [a for a in head if a in VERBOSE_FLAGS]
        return super().parse_args(ctx, [*flags[:1], *[a for a in head if a not in VERBOSE_FLAGS], *tail])


class RunsGroup(TyperGroup):
    """``pipe runs``: ``list`` is the default, so ``pipe runs [CONFIG]`` still lists (as before the group)."""

    def parse_args(self, ctx, args: list[str]) -> list[str]:
        if not args or (args[0] not in self.commands and args[0] not in ctx.help_option_names):
            args = ["list", *args]
        return super().parse_args(ctx, args)


app = typer.Typer(cls=PipeGroup, add_completion=True, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="narmax-pipe: transparent NARMAX controller models from robot logs. Tables fit the "
                  "terminal; piped or redirected they print at their full width, never cut (--json "
                  "prints the same as JSON).")
cache_app = typer.Typer(no_args_is_help=True, help="Inspect and clean the cache.")
app.add_typer(cache_app, name="cache")
runs_app = typer.Typer(cls=RunsGroup, help="The run history: list runs, show one, diff two "
                       "(`pipe runs [CONFIG]` lists). Piped, the tables print whole; --json for scripts.")
app.add_typer(runs_app, name="runs")

out = Console(soft_wrap=True)
err = Console(stderr=True, soft_wrap=True)
VERBOSE = {"on": False}
FULL_WIDTH = 100_000  # "as wide as the content": a rich table never grows past its natural width


def fit_width(console: Console) -> None:
    """A console that is not a terminal (a pipe, a file) prints tables whole instead of cut to 80 columns."""
    if not console.is_terminal:
        console.width = FULL_WIDTH


def _fail(exc: BaseException) -> None:
    code = getattr(exc, "exit_code", 1) if isinstance(exc, PipeError) else 1
    if VERBOSE["on"]:
        tb = getattr(exc, "traceback", None) or "".join(traceback.format_exception(exc))
        err.print(tb, markup=False, highlight=False)
    message = str(exc) if isinstance(exc, PipeError) else f"{type(exc).__name__}: {exc}"
    err.print(f"Error: {message}", markup=False, highlight=False)
    raise typer.Exit(code)


def get_plugin_manager():
    """The process-wide plugin manager: every plugin imported, so only commands that need it call it."""
    from pipeline.plugins import get_plugin_manager as manager

    return manager()


def _load(config: Path, cache: Path | None = None, overrides: list[str] | None = None):
    from pipeline.config import load_pipeline

    pipeline = load_pipeline(config, get_plugin_manager(), cache_dir=cache, overrides=overrides)
    return pipeline.plugin_manager, pipeline  # with the config's own plugins (format, export hooks)


def complete_stage(ctx: typer.Context, incomplete: str) -> list[str]:
    """Shell completion of STAGE arguments: the ids (and STAGE.OUTPUT names) of the config on the line."""
    from pipeline.config import load_pipeline

    try:
        config = ctx.params.get("config")
        pipeline = load_pipeline(Path(config), get_plugin_manager())
    except Exception:  # noqa: BLE001 - completion must never fail loudly
        return []
    names = list(pipeline.variants) + [
        name for sid in pipeline.order
        for name in (sid, *(f"{sid}.{o}" for o in pipeline.stages[sid].spec.outputs[1:]))
    ]
    return [n for n in names if n.startswith(incomplete)]


SET_HELP = ("Override a parameter: STAGE.PARAM=VALUE (VALUE read as YAML; nested STAGE.A.B=...; "
            "vars.NAME=...; sweep with STAGE.matrix.PARAM=[...]). Repeatable.")


@app.callback()
def main(verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Show tracebacks.")] = False) -> None:
    VERBOSE["on"] = verbose
    fit_width(out)
    fit_width(err)


@app.command()
def run(
    config: Annotated[Path, typer.Argument(help="Pipeline YAML file.")],
    force: Annotated[list[str] | None, typer.Option("--force", help="Rerun STAGE (and what depends on it) "
                                                    "even if cached; '--force' alone reruns every stage.")] = None,
    until: Annotated[str | None, typer.Option("--until", help="Run only STAGE and what it depends on.",
                                              autocompletion=complete_stage)] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Print the plan: what runs, what hits the cache.")] = False,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Stages side by side and worker processes "
                                      "(default 1: serial, measured faster today; 0: one per core).")] = 1,
    executor: Annotated[str | None, typer.Option(help="Executor for per-item work: process (default), "
                                                 "serial, dask.")] = None,
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address (tcp://host:8786); "
                                                  "implies --executor dask.")] = None,
    cache: Annotated[Path | None, typer.Option(help="Cache folder (overrides the config).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print a machine-readable run summary.")] = False,
    set_: Annotated[list[str] | None, typer.Option("--set", help=SET_HELP)] = None,
    rehash: Annotated[bool, typer.Option("--rehash", help="Hash the content of the files ingest stages read "
                                         "and rerun those whose content changed, even with the same size and "
                                         "mtime (config: `inputs: hash`).")] = False,
) -> None:
    """Run a pipeline, reusing every cached stage whose code, params and inputs are unchanged."""
    if not (dry_run or force or executor or scheduler or rehash):
        from pipeline.warm import replay

        try:  # nothing changed since the last run: its record answers, no plugin is imported
            summary = replay(config, cache=cache, overrides=set_, until=until, jobs=jobs)
        except PipeError as exc:
            _fail(exc)
            return
        if summary is not None:
            from pipeline.run_index import remember

            remember(Path.cwd(), Path(summary["cache"]))  # as the full path does
            _report_run(summary, as_json, config, cache, Path(summary["cache"]))
            return
    from pipeline.cache import damage_message
    from pipeline.executors import default_jobs
    from pipeline.runner import Runner

    try:
        pm, pipeline = _load(config, cache, set_)
        runner = Runner(pipeline, pm, jobs=jobs or default_jobs(),
                        executor=executor or ("dask" if scheduler else None),
                        executor_options={"scheduler": scheduler} if scheduler else None,
                        force=list(force or []), until=until,
                        progress=(not as_json) and sys.stderr.isatty(), rehash=rehash)
        if dry_run:
            plan = runner.plan(verify=True)
            if as_json:
                print(json.dumps([{"id": p.stage_id, "type": p.stage_type, "action": p.action, "key": p.key,
                                   "variant": pipeline.stages[p.stage_id].variant,
                                   **({"damage": [list(d) for d in p.damage]} if p.damage else {})}
                                  for p in plan], indent=1, default=str))
                return
            table = RichTable("stage", "type", "action", "key", title=f"plan: {pipeline.name}")
            actions = {"hit": "[green]cached[/]", "run": "[yellow]run[/]",
                       "damaged": "[red]damaged[/] (quarantined and rebuilt by the run)"}
            for p in plan:
                table.add_row(escape(p.stage_id), p.stage_type, actions[p.action], p.key[:12])
            out.print(table)
            for p in plan:
                if p.damage:
                    out.print(escape(damage_message(runner.cache.describe(p.key), list(p.damage))), highlight=False)
            _print_expansion(pipeline)
            return
        from pipeline.run_index import remember

        remember(Path.cwd(), pipeline.cache_dir)  # so that `pipe runs` finds this history from here
        summary = runner.run()
    except PipeError as exc:
        if as_json and getattr(exc, "summary", None) is not None:
            print(json.dumps(exc.summary, indent=1, default=str))
        _fail(exc)
        return
    _report_run(summary, as_json, config, cache, pipeline.cache_dir)


def _report_run(summary: dict[str, Any], as_json: bool, config: Path, cache: Path | None, cache_dir: Path) -> None:
    """What ``pipe run`` prints after a run (the full path's or a replayed one): JSON, or the table and where."""
    if as_json:
        print(json.dumps(summary, indent=1, default=str))
        return
    _print_summary(summary)
    _print_where(config, cache, cache_dir, summary.get("run_id"))


def _print_where(config: Path, cache: Path | None, cache_dir: Path, run_id: str | None) -> None:
    """The run's id with a ``pipe runs show`` line that works from here, and where results went without a root."""
    from pipeline.history import HISTORY_FILE
    from pipeline.project import ROOT_MARKERS, marked_root
    from pipeline.run_index import shown_path

    here = Path.cwd()
    if cache is None and marked_root(config.resolve().parent) is None:
        out.print(f"note: no project root ({', '.join(ROOT_MARKERS)}) at or above {shown_path(config.parent, here)}: "
                  f"the cache is {shown_path(cache_dir, here)} (a pipe.toml marks a project root; cache: and "
                  "output: in the config or --cache choose the folders)", highlight=False, markup=False)
    if run_id:
        default = _cache_root(None, None)
        found = (default / HISTORY_FILE).resolve() == (cache_dir / HISTORY_FILE).resolve()
        where = [] if found else ["--cache", shown_path(cache_dir, here)]
        out.print(f"run {run_id} ({shlex.join(['pipe', 'runs', 'show', run_id, *where])})",
                  highlight=False, markup=False)


def _print_expansion(pipeline) -> None:
    """One line per swept stage (and the stages that expanded with it) and the overrides applied."""
    for base, ids in pipeline.variants.items():
        out.print(f"matrix: {base} -> {len(ids)} stages", highlight=False, markup=False)
    for key, value in pipeline.overrides.items():
        out.print(f"override: {key}={json.dumps(value, default=str)}", highlight=False, markup=False)


def _print_summary(summary: dict[str, Any]) -> None:
    table = RichTable("stage", "type", "status", "seconds", "rows", title=f"{summary['pipeline']}")
    for s in summary["stages"]:
        rows = ", ".join(f"{k}={v['rows']}" for k, v in s.get("outputs", {}).items())
        status = {"hit": "[green]cached[/]", "run": "[yellow]ran[/]"}.get(s["status"], s["status"])
        table.add_row(escape(s["id"]), s["type"], status, f"{s.get('seconds', 0):.2f}", rows)
    out.print(table)
    for s in summary["stages"]:
        for w in s.get("warnings", []):
            out.print(f"[yellow]warning[/] {escape(s['id'])}: {escape(str(w))}", highlight=False)
    for w in summary.get("warnings", []):  # the run's own: its history could not be written, ...
        err.print(f"[yellow]warning[/] {escape(str(w))}", highlight=False)
    out.print(f"done in {summary['seconds']:.2f} s; outputs in {summary['output']}")


@app.command()
def stages(
    name: Annotated[str | None, typer.Argument(help="Show one stage type.")] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
    markdown: Annotated[bool, typer.Option("--markdown", help="Print the reference as Markdown.")] = False,
) -> None:
    """Every registered stage type: params with types, defaults and docs, and its plugin."""
    try:
        registry = get_plugin_manager().stages
    except PipeError as exc:
        _fail(exc)
        return
    from pipeline.docs import describe_stage, flatten_params, stages_markdown

    selected = [registry[name]] if name in registry else sorted(registry.values(), key=lambda s: s.name)
    if name and name not in registry:
        _fail(ConfigError(f"unknown stage type {name!r}"))
    if markdown:
        print(stages_markdown(selected))
        return
    docs = [describe_stage(s) for s in selected]
    if as_json:
        print(json.dumps(docs, indent=1, default=str))
        return
    for d in docs:
        out.print(f"[bold]{d['name']}[/]  [dim](plugin {d['plugin']}, version {d['version']})[/]")
        if d["doc"]:
            out.print(f"  {d['doc']}", highlight=False)
        ins = ", ".join(i["name"] + ("?" if i["optional"] else "") + ("*" if i["many"] else "")
                        for i in d["inputs"]) or "-"
        out.print(f"  inputs: {ins}   outputs: {', '.join(d['outputs'])}", highlight=False)
        for p in flatten_params(d["params"]):
            default = "required" if p["required"] else f"default {p['default']!r}"
            indent = "  " * p["name"].count(".")
            out.print(f"    {indent}[cyan]{escape(p['name'])}[/]: {escape(p['type'])} ({escape(default)}) "
                      f"{escape(p['description'])}", highlight=False)
        out.print()


@app.command()
def show(
    config: Annotated[Path, typer.Argument(help="Pipeline YAML file.")],
    stage: Annotated[str, typer.Argument(help="STAGE or STAGE.OUTPUT", autocompletion=complete_stage)],
    rows: Annotated[int, typer.Option("--rows", "-n", help="Rows to print.")] = 10,
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Write the whole table (.parquet or .csv).")] = None,
    cache: Annotated[Path | None, typer.Option(help="Cache folder (overrides the config).")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help=SET_HELP)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print schema, meta and rows as JSON.")] = False,
) -> None:
    """Schema, row count and head of a cached output (a model prints as its equation)."""
    try:
        pm, pipeline = _load(config, cache, set_)
        sid, name, table = _cached_output(pm, pipeline, config, stage, set_)
        node = pipeline.stages[sid]
    except PipeError as exc:
        _fail(exc)
        return
    if as_json:
        df = table.df
        print(json.dumps({"stage": sid, "output": name, "type": node.type, "rows": df.height,
                          "schema": {k: str(v) for k, v in df.schema.items()}, "meta": dict(table.meta),
                          "files": list(table.files), "head": df.head(rows).to_dicts()}, indent=1, default=str))
        return
    if output is not None:
        _export(table.df, output)
        out.print(f"wrote {table.df.height} rows to {output}")
        return
    out.print(f"[bold]{sid}.{name}[/] ({node.type}): {table.df.height} rows x {table.df.width} columns")
    out.print("schema: " + ", ".join(f"{k}: {v}" for k, v in table.df.schema.items()), highlight=False)
    rendered = pm.hook.pipe_format_table(table=table)
    if rendered:
        out.print(rendered, highlight=False, markup=False)
    import polars as pl

    with pl.Config(tbl_rows=rows, tbl_cols=12, fmt_str_lengths=60):
        out.print(str(table.df.head(rows)), highlight=False, markup=False)


def _cached_output(pm, pipeline, config: Path, ref: str, overrides: list[str] | None):
    """(stage id, output, Table) of ``STAGE[.OUTPUT]`` as cached for the current config, or a PipeError."""
    from pipeline.api import resolve_output
    from pipeline.runner import Runner

    sid, name = resolve_output(pipeline, ref)
    runner = Runner(pipeline, pm)
    planned = {p.stage_id: p for p in runner.plan()}[sid]
    if not planned.cached:
        command = shlex.join(["pipe", "run", str(config), *[a for o in overrides or [] for a in ("--set", o)],
                              "--until", sid])
        raise PipeError(f"stage {sid!r} has no cached output for the current config; run '{command}' first")
    return sid, name, runner.cache.load(planned.key, name)


def _export(df, path: Path) -> None:
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        df.write_parquet(path)
    elif suffix == ".csv":
        nested = [c for c, t in df.schema.items() if t.is_nested()]
        import polars as pl

        flat = df.with_columns([pl.col(c).cast(pl.List(pl.String)).list.join(" ") for c in nested]) if nested else df
        flat.write_csv(path)
    else:
        _fail(ConfigError(f"--output must end in .parquet or .csv, got {path.name!r}"))


@app.command()
def plugins(as_json: Annotated[bool, typer.Option("--json")] = False) -> None:
    """Registered plugins and the hooks each implements."""
    try:
        pm = get_plugin_manager()
        hooks = pm.plugin_hooks()
        owners: dict[str, list[str]] = {}
        for spec in pm.stages.values():
            owners.setdefault(spec.plugin, []).append(spec.name)
    except PipeError as exc:
        _fail(exc)
        return
    if as_json:
        print(json.dumps({n: {"hooks": h, "stages": sorted(owners.get(n, []))} for n, h in hooks.items()}, indent=1))
        return
    table = RichTable("plugin", "hooks", "stages")
    for name, hs in sorted(hooks.items()):
        table.add_row(name, ", ".join(hs), ", ".join(sorted(owners.get(name, []))))
    out.print(table)


def _cache_root(config: Path | None, cache: Path | None) -> Path:
    if cache is not None:
        return cache
    if config is not None:
        return _load(config)[1].cache_dir
    return Path(os.environ.get("PIPE_CACHE") or project_root(Path.cwd()) / "datasets" / "cache")


@cache_app.command("ls")
def cache_ls(
    config: Annotated[Path | None, typer.Argument(help="Only this pipeline's cache.")] = None,
    cache: Annotated[Path | None, typer.Option(help="Cache folder.")] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Cached entries: key, stage, pipeline, rows, size."""
    from pipeline.cache import Cache

    try:
        root = _cache_root(config, cache)
        store = Cache(root)
        entries = list(store.entries())
        unlisted = store.unlisted()
    except PipeError as exc:
        _fail(exc)
        return
    rows = [{"key": e.key, "stage": e.manifest.get("stage_id"), "type": e.manifest.get("type"),
             "pipeline": e.manifest.get("pipeline"), "rows": e.manifest.get("rows"), "bytes": e.size}
            for e in entries]
    if as_json:
        print(json.dumps(rows, indent=1))
        return
    table = RichTable("key", "stage", "type", "pipeline", "rows", "size", title=str(root))
    for r in rows:
        table.add_row(r["key"][:12], str(r["stage"]), str(r["type"]), str(r["pipeline"]),
                      ", ".join(f"{k}={v}" for k, v in (r["rows"] or {}).items()), f"{r['bytes'] / 1e6:.2f} MB")
    out.print(table)
    out.print(f"{len(rows)} entries, {sum(r['bytes'] for r in rows) / 1e6:.2f} MB")
    _report_unlisted(root, unlisted)


def _report_unlisted_warning(root: Path, unlisted: list[tuple[str, str]]) -> None:
    for folder, problem in unlisted:
        err.print(f"warning: {root / folder} {problem}; its entries are left as they are",
                  markup=False, highlight=False)


def _report_unlisted(root: Path, unlisted: list[tuple[str, str]]) -> None:
    """Folders of ``objects/`` that could not be listed: named on stderr, exit 1 (the listing is incomplete)."""
    for folder, problem in unlisted:
        err.print(f"Error: {root / folder} {problem}", markup=False, highlight=False)
    if unlisted:
        raise typer.Exit(1)


@cache_app.command("clear")
def cache_clear(
    keep: Annotated[list[Path] | None, typer.Option("--keep", help="Keep the entries these configs use now "
                                                    "(garbage-collect the rest).")] = None,
    cache: Annotated[Path | None, typer.Option(help="Cache folder.")] = None,
    yes: Annotated[bool, typer.Option("--yes", "-y", help="Do not ask.")] = False,
) -> None:
    """Remove cached entries: all of them, or all but those the --keep configs reference."""
    from pipeline.cache import Cache
    from pipeline.runner import Runner

    try:
        keep_keys: set[str] = set()
        root = cache
        for cfg in keep or []:
            pm, pipeline = _load(cfg, cache)
            root = root or pipeline.cache_dir
            runner = Runner(pipeline, pm)
            keep_keys |= {p.key for p in runner.plan()}
            if runner.unavailable:  # its keys are not those of its entries: keeping "them" would keep nothing
                sid, why = next(iter(runner.unavailable.items()))
                raise PipeError(f"--keep {cfg}: cannot tell which entries it uses, because stage {sid!r} cannot "
                                f"read its inputs ({why}); nothing removed: restore them, or clear without "
                                f"--keep {cfg}")
        root = root or _cache_root(None, None)
        store = Cache(root)
        entries = list(store.entries())
        doomed = [e for e in entries if e.key not in keep_keys]
        kept = len(entries) - len(doomed)
        _report_unlisted_warning(root, store.unlisted())
        if not doomed:
            out.print("nothing to remove")
            return
        if not yes and sys.stdin.isatty() and not typer.confirm(f"remove {len(doomed)} entries from {root}?"):
            raise typer.Exit(1)
        for e in doomed:
            store.remove(e.key)
        store.clean_stale()
    except PipeError as exc:
        _fail(exc)
        return
    out.print(f"removed {len(doomed)} entries from {root}; kept {kept}")


@cache_app.command("verify")
def cache_verify(
    config: Annotated[Path | None, typer.Argument(help="Only the entries this pipeline uses now.")] = None,
    cache: Annotated[Path | None, typer.Option(help="Cache folder.")] = None,
    repair: Annotated[bool, typer.Option("--repair", help="Move damaged entries to quarantine/ (the next "
                                         "run rebuilds them).")] = False,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Check every entry's files against the content hashes of its manifest; exit 1 if any is damaged."""
    from pipeline.cache import Cache, damage_message
    from pipeline.integrity import MANIFEST, NO_HASHES
    from pipeline.runner import Runner

    try:
        if config is not None:
            pm, pipeline = _load(config, cache)
            store = Cache(cache or pipeline.cache_dir)
            keys = [p.key for p in Runner(pipeline, pm).plan() if p.cached]
        else:
            store = Cache(_cache_root(None, cache))
            store.check_root()
            keys = store.entry_keys()
        unlisted = store.unlisted() if config is None else []
        report = [{"key": k, "entry": store.describe(k), "problems": store.verify(k)} for k in keys]
    except PipeError as exc:
        _fail(exc)
        return
    # entries without hashes predate them (format 1 keys, never looked up now); in a config's plan
    # (format 2 keys) a manifest without hashes was edited, which is damage
    legacy = [r for r in report if config is None and r["problems"] == [(MANIFEST, NO_HASHES)]]
    damaged = [r for r in report if r["problems"] and r not in legacy]
    for r in damaged if repair else ():
        try:
            with store.lock(r["key"]):  # as a run does: never move aside an entry a run just rebuilt
                where = store.quarantine(r["key"], r["problems"]) if store.verify(r["key"]) else None
        except PipeError as exc:  # e.g. an unreadable entry that cannot be moved
            where, r["repair_error"] = None, str(exc)
        r["quarantined"] = str(where) if where else None
    if as_json:
        print(json.dumps({"root": str(store.root), "checked": len(report), "damaged": damaged,
                          "unverifiable": [r["key"] for r in legacy],
                          "unlisted": [{"folder": f, "problem": p} for f, p in unlisted]}, indent=1))
    else:
        for r in damaged:
            err.print(damage_message(r["entry"], r["problems"]), markup=False, highlight=False)
            if r.get("quarantined"):
                err.print(f"  moved to {r['quarantined']}", markup=False, highlight=False)
            if r.get("repair_error"):
                err.print(f"  not moved: {r['repair_error']}", markup=False, highlight=False)
        for r in legacy:
            err.print(f"unverifiable: {r['entry']} {NO_HASHES}; no run of this version uses it "
                      "(`pipe cache clear --keep CONFIG` removes it)", markup=False, highlight=False)
        for folder, problem in unlisted:
            err.print(f"{store.root / folder} {problem}", markup=False, highlight=False)
        out.print(f"checked {len(report)} entries in {store.root}: {len(damaged)} damaged"
                  + (", moved to quarantine" if repair and damaged else "")
                  + (f"; {len(unlisted)} folders of objects/ could not be listed, their entries unchecked"
                     if unlisted else ""), highlight=False)
    if damaged or unlisted:
        raise typer.Exit(1)


@app.command("export")
def export_cmd(
    config: Annotated[Path, typer.Argument(help="Pipeline YAML file.")],
    stage: Annotated[str, typer.Argument(help="STAGE or STAGE.OUTPUT (a model table).",
                                         autocompletion=complete_stage)],
    format: Annotated[str, typer.Option("--format", "-f", help="python | json | latex | c (or a plugin's).")],
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", help="Regular file to write, replaced atomically; a link is written through; "
        "'-': stdout (the default).")] = None,
    cache: Annotated[Path | None, typer.Option(help="Cache folder (overrides the config).")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help=SET_HELP)] = None,
) -> None:
    """Export a cached output through the plugin that knows it: a model as code, JSON or equations."""
    from pipeline.exporting import export_table
    from pipeline.outfile import OutputFileError, is_stdout, write_file

    try:
        pm, pipeline = _load(config, cache, set_)
        sid, name, table = _cached_output(pm, pipeline, config, stage, set_)
        result = export_table(pm, table, format, f"{sid}.{name}")
    except PipeError as exc:
        _fail(exc)
        return
    data = result.encode() if isinstance(result, str) else result
    if output is None or is_stdout(output):
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
        return
    try:
        written = write_file(output, data)  # regular files only, atomically (pipeline/outfile.py)
    except OutputFileError as exc:
        _fail(exc)
        return
    through = f" (through the link {output})" if written != output else ""
    err.print(f"wrote {sid}.{name} as {format} to {written}{through}", highlight=False, markup=False)


@app.command()
def inspect(
    path: Annotated[str, typer.Argument(help="A data file, folder or glob (e.g. a ROS bag).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
) -> None:
    """What a data file holds (a bag's topics, types, rates, laser) and the config lines to read it."""
    try:
        report = get_plugin_manager().hook.pipe_inspect(path=path, as_json=as_json)
        if report is None:
            import glob

            found = Path(path).expanduser().exists() or glob.glob(path)
            raise DataError("no such file or folder" if not found else
                            "no plugin reads this kind of data ('pipe plugins' lists the plugins "
                            "and their hooks: pipe_inspect)", source=path)
    except PipeError as exc:
        _fail(exc)
        return
    print(report)


@app.command()
def dag(
    config: Annotated[Path, typer.Argument(help="Pipeline YAML file.")],
    mermaid: Annotated[bool, typer.Option("--mermaid", help="Print a Mermaid flowchart.")] = False,
    set_: Annotated[list[str] | None, typer.Option("--set", help=SET_HELP)] = None,
) -> None:
    """The pipeline's graph: every stage with its type and the outputs it reads (matrices expanded)."""
    from pipeline.dag import dag_mermaid, dag_text

    try:
        _, pipeline = _load(config, None, set_)
    except PipeError as exc:
        _fail(exc)
        return
    print(dag_mermaid(pipeline) if mermaid else dag_text(pipeline))


RUNS_CACHE_HELP = ("Cache folder (default: the config's; without a config the project's, ./datasets/cache, "
                   "and those of the configs `pipe run` ran from this folder).")


def _history_roots(cache: Path | None) -> list[Path]:
    """Where ``pipe runs`` reads without a config: ``--cache``, else the default and the caches used from here."""
    if cache is not None or os.environ.get("PIPE_CACHE"):
        return [_cache_root(None, cache)]
    from pipeline.history import HISTORY_FILE
    from pipeline.run_index import history_roots

    return history_roots(_cache_root(None, None), Path.cwd(), HISTORY_FILE)


def _root_of(cache: Path | None, run_ids: list[str]) -> Path:
    """The history that holds every one of ``run_ids`` (the first place looked when none does)."""
    from pipeline.history import History
    from pipeline.run_index import root_holding

    def holds(root: Path, rid: str) -> bool:
        try:
            History(root).get(rid)
        except (KeyError, PipeError):
            return False
        return True

    roots = _history_roots(cache)
    return roots[0] if len(roots) == 1 else root_holding(roots, run_ids, holds)


@runs_app.command("list")
def runs_list(
    config: Annotated[Path | None, typer.Argument(help="Only this pipeline's runs (and its cache).")] = None,
    cache: Annotated[Path | None, typer.Option(help=RUNS_CACHE_HELP)] = None,
    limit: Annotated[int, typer.Option(help="Show at most this many runs.")] = 50,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Runs, newest first: id, pipeline, start, status, seconds, overrides, git revision."""
    from pipeline.history_cli import list_command

    try:
        if config is not None:
            list_command(_cache_root(config, cache), _load(config, cache)[1].name, limit, as_json, out)
        else:
            _list_everywhere(_history_roots(cache), limit, as_json)
    except PipeError as exc:
        _fail(exc)


def _list_everywhere(roots: list[Path], limit: int, as_json: bool) -> None:
    """``pipe runs`` without a config: each history found from here, or where it looked."""
    from pipeline.history import HISTORY_FILE, History
    from pipeline.history_cli import list_command

    found = [r for r in roots if (r / HISTORY_FILE).is_file()] or roots[:1]
    if as_json and len(found) > 1:
        records = [{**rec.as_dict(), "cache": str(r)} for r in found for rec in History(r).runs(limit=limit)]
        print(json.dumps(sorted(records, key=lambda d: d["started"] or 0, reverse=True)[:limit], indent=1,
                         default=str))
        return
    for root in found:
        list_command(root, None, limit, as_json, out)
    if not as_json and not (found[0] / HISTORY_FILE).is_file():
        out.print(f"no run history in {found[0]}, and no config was run from {Path.cwd()} (a config's runs are "
                  "in its cache: 'pipe runs CONFIG' or 'pipe runs --cache FOLDER' lists them)",
                  highlight=False, markup=False)


@runs_app.command("show")
def runs_show(
    run_id: Annotated[str, typer.Argument(metavar="ID", help="A run id or a unique prefix of one.")],
    cache: Annotated[Path | None, typer.Option(help=RUNS_CACHE_HELP)] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """One run: its config, overrides, error and every stage's status, key, rows and metrics."""
    from pipeline.history_cli import show_command

    try:
        show_command(_root_of(cache, [run_id]), run_id, as_json, out)
    except PipeError as exc:
        _fail(exc)


@runs_app.command("diff")
def runs_diff(
    a: Annotated[str, typer.Argument(metavar="A", help="The earlier run (id or unique prefix).")],
    b: Annotated[str, typer.Argument(metavar="B", help="The later run.")],
    cache: Annotated[Path | None, typer.Option(help=RUNS_CACHE_HELP)] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """What changed from run A to run B: config, overrides, and per stage key, status, rows, metrics."""
    from pipeline.history_cli import diff_command

    try:
        diff_command(_root_of(cache, [a, b]), a, b, as_json, out)
    except PipeError as exc:
        _fail(exc)


@app.command()
def ui(
    config: Annotated[list[Path] | None, typer.Argument(help="Pipeline YAML files to show (default: configs/*.yaml).")] = None,
    port: Annotated[int, typer.Option(help="Port to listen on.", min=1, max=65535)] = 8765,
    host: Annotated[str, typer.Option(help="Address to bind; other than loopback exposes the view to the network.")] = "127.0.0.1",
) -> None:
    """Serve a read-only local web view of pipelines, stages, cached outputs, run history and reports."""
    from pipeline.ui.app import check_bind, find_configs, serve

    try:
        try:
            warning = check_bind(host, port)
        except ValueError as exc:
            raise typer.BadParameter(str(exc)) from None
        if warning:
            err.print(f"[yellow]warning[/] {escape(warning)}", highlight=False, soft_wrap=True)
        configs = list(config or []) or find_configs(project_root(Path.cwd()))
        if not configs:
            raise ConfigError("no pipeline configs given and none found under configs/")
        serve(configs, host=host, port=port, echo=out.print)
    except PipeError as exc:
        _fail(exc)


def normalise_argv(argv: list[str]) -> list[str]:
    """Let ``--force`` take an optional stage: alone (before an option, a config file or the end) it means all."""
    fixed: list[str] = []
    for i, arg in enumerate(argv):
        fixed.append(arg)
        if arg == "--force":
            nxt = argv[i + 1] if i + 1 < len(argv) else None
            if nxt is None or nxt.startswith("-") or nxt.endswith((".yaml", ".yml")):
                fixed.append("*")
    return fixed


def entry() -> None:
    """Console-script entry point (``pipe``)."""
    sys.argv[1:] = normalise_argv(sys.argv[1:])
    app()
