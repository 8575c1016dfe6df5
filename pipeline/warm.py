"""A warm rerun decided before any plugin loads: the last run's record, checked against the disk.

Loading a pipeline imports every plugin and with them polars, numpy, pyarrow
and pydantic (about a second); when nothing changed since the last run, none of
that is needed to know that every stage will hit the cache. So each successful
run leaves a small record in its cache (``<cache>/warm/<name>.json``, the name
a digest of the config's absolute path, its overrides and ``--until``) holding:

- the config's SHA-256, the interpreter, the working folder, the environment
  variables that change plugin loading, and ``sys.path`` with each folder's
  mtime (installing or removing a package changes ``site-packages``);
- every source file the keys read (``codehash.sources`` of each stage) and every
  imported module of the engine and of the plugins' packages, each with its
  size, mtime, ctime, inode and SHA-256, and the mtime of each one's folder
  (a file added beside it can change what an import finds);
- for stages whose key has a ``fingerprint`` of outside data, a snapshot of what
  their ``watch`` names (sizes and times of every file and folder under it);
- the plan: every stage's id, type, key and variant.

:func:`replay` checks all of it with ``stat`` (a file whose stat changed, or
that changed within two seconds of being recorded, git's "racily clean" rule,
is compared by content hash instead), verifies every entry's content hashes as
a cache hit always does, and then does what the full path does for a run of
hits: the history, the output folder's links and ``summary.json``, and the same
summary (``pipeline.summary.stage_result`` builds both). Anything that does not
match, a damaged or missing entry included, returns None and the caller takes
the full path, which quarantines and rebuilds what it must. Not recorded, so
always the full path: configs given as dicts, pipelines with a fingerprint and
no ``watch``, runs that hash their input files (``--rehash``, ``inputs: hash``),
and plugins that implement lifecycle hooks (a replay would not call them).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import resource
import sys
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from pipeline.project import locations, project_root

FORMAT = 1
FOLDER = "warm"
RACY_NS = 2_000_000_000  # a file changed this close to its recording may change again unseen (git's rule)
ENVIRONMENT = ("PIPE_NO_BUILTINS", "PIPE_TRACE_HOOKS", "PYTHONPATH")  # PIPE_NO_REPLAY=1: always the full path
#: hooks a run of cache hits calls: a plugin implementing one is called only by the full path
LIFECYCLE_HOOKS = ("pipe_before_run", "pipe_after_run", "pipe_before_stage", "pipe_after_stage",
                   "pipe_on_stage_error")


def record_name(config: Path, overrides: Mapping[str, Any], until: str | None) -> str:
    """The record's file name: a digest of what selects the run (not of what it finds)."""
    text = json.dumps([str(Path(config).resolve()), dict(overrides), until], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32] + ".json"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _stat_key(path: Path) -> list[int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino]


def _folder_mtime(path: str) -> int | None:
    try:
        return os.stat(path).st_mtime_ns
    except OSError:
        return None


def snapshot(roots: Iterable[str | Path]) -> list[list[Any]]:
    """Sizes and times of every file and folder at or under ``roots`` (what a fingerprint may read)."""
    out: list[list[Any]] = []
    for root in roots:
        root = Path(root).expanduser().absolute()
        out.append([str(root), _stat_key(root)])
        if root.is_dir():
            for folder, dirs, files in os.walk(root):
                dirs.sort()
                for name in [*dirs, *sorted(files)]:
                    path = Path(folder, name)
                    out.append([str(path), _stat_key(path)])
    return out


def _environment() -> dict[str, Any]:
    return {"python": [sys.executable, sys.version], "cwd": os.getcwd(),
            "env": {k: os.environ.get(k) for k in ENVIRONMENT},
            "sys_path": [[p, _folder_mtime(p or ".")] for p in sys.path]}


# ---------------------------------------------------------------------------
# Recording (after a successful run, with everything loaded)
# ---------------------------------------------------------------------------


def _code_files(runner: Any, specs: list[Any]) -> set[Path]:
    from pipeline.codehash import sources

    files: set[Path] = set()
    for spec in specs:
        files |= sources(spec)
    tops = {"pipeline"}
    for plugin in runner.pm.pm.get_plugins():
        name = getattr(plugin, "__name__", None) or type(plugin).__module__
        tops.add(str(name).split(".", 1)[0])
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None)
        if name.split(".", 1)[0] in tops and isinstance(file, str) and file.endswith(".py"):
            files.add(Path(file))
    return {f.resolve() for f in files}


def recordable(runner: Any) -> bool:
    """Whether a replay could stand in for this runner's next run (see the module docstring)."""
    pipeline = runner.pipeline
    path = Path(str(pipeline.path)) if pipeline.path else None
    if path is None or not path.is_file() or os.environ.get("PIPE_TRACE_HOOKS") or getattr(runner, "rehash", False):
        return False
    if any(node.spec.fingerprint is not None and node.spec.watch is None for node in pipeline.stages.values()):
        return False
    return not any(getattr(runner.pm.hook, hook).get_hookimpls() for hook in LIFECYCLE_HOOKS)


def record(runner: Any, summary: Mapping[str, Any]) -> Path | None:
    """Write the record of ``runner``'s successful run into its cache; its path (None: not recordable)."""
    if not summary.get("ok") or not recordable(runner):
        return None
    pipeline = runner.pipeline
    config = Path(str(pipeline.path))
    selected = [pipeline.stages[s["id"]] for s in summary["stages"]]
    now = time.time_ns()
    code = []
    for f in sorted(_code_files(runner, [node.spec for node in selected])):
        key = _stat_key(f)
        if key is not None:
            code.append([str(f), key, _sha256(f), now - key[1] < RACY_NS])
    folders = sorted({str(Path(f).parent) for f, *_ in code})
    watched = [root for node in selected if node.spec.watch is not None for root in node.spec.watch(node.params)]
    doc = {
        "format": FORMAT,
        **_environment(),
        "config": {"path": str(config.resolve()), "sha256": _sha256(config)},
        "overrides": dict(pipeline.overrides),
        "until": runner.until,
        "code": code,
        "folders": [[d, _folder_mtime(d)] for d in folders],
        "watch": [str(Path(r).expanduser().absolute()) for r in watched],
        "watched": snapshot(watched),
        "pipeline": pipeline.name,
        "cache": str(pipeline.cache_dir),
        "output": str(pipeline.output_dir),
        "stages": [[s["id"], s["type"], s["key"], s.get("variant") or {}] for s in summary["stages"]],
    }
    folder = Path(pipeline.cache_dir) / FOLDER
    target = folder / record_name(config, pipeline.overrides, runner.until)
    tmp = folder / f".{target.name}.{os.getpid()}.tmp"
    with contextlib.suppress(OSError):
        folder.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(doc, default=str))
        os.replace(tmp, target)
        return target
    with contextlib.suppress(OSError):
        tmp.unlink(missing_ok=True)
    return None


# ---------------------------------------------------------------------------
# Replaying (in a fresh `pipe run`, before anything heavy is imported)
# ---------------------------------------------------------------------------


def _code_unchanged(code: list[list[Any]]) -> bool:
    for path, key, digest, racy in code:
        if racy or _stat_key(Path(path)) != key:
            try:
                if _sha256(Path(path)) != digest:
                    return False
            except OSError:
                return False
    return True


def find(config: Path, *, cache: Path | None = None, overrides: list[str] | None = None,
         until: str | None = None) -> dict[str, Any] | None:
    """The last run's record if everything it depends on is unchanged, else None."""
    from pipeline.overrides import parse_overrides
    from pipeline.yamlpos import read_config

    parsed, problems = parse_overrides(overrides or [])
    if problems:
        return None  # the full path reports them
    chosen = {".".join(o.keys): o.value for o in parsed}
    data = read_config(Path(config))  # bounded, regular files only (a FIFO or /dev/zero: ConfigError)
    if cache is not None:
        cache_dir = Path(cache)
    else:
        import yaml

        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
        doc = yaml.load(data, Loader=loader)  # noqa: S506 - a safe loader
        if not isinstance(doc, dict):
            return None
        cache_dir, _ = locations(doc, str(doc.get("name")), project_root(Path(config).resolve().parent), None)
    path = cache_dir / FOLDER / record_name(Path(config), chosen, until)
    rec = json.loads(path.read_text())
    if (not isinstance(rec, dict) or rec.get("format") != FORMAT or rec.get("cache") != str(cache_dir)
            or json.dumps(rec.get("overrides"), sort_keys=True, default=str)
            != json.dumps(chosen, sort_keys=True, default=str) or rec.get("until") != until):
        return None
    here = _environment()
    if any(rec.get(k) != v for k, v in here.items()):
        return None
    if rec["config"] != {"path": str(Path(config).resolve()), "sha256": hashlib.sha256(data).hexdigest()}:
        return None
    if any(_folder_mtime(d) != m for d, m in rec["folders"]) or not _code_unchanged(rec["code"]):
        return None
    if snapshot(rec["watch"]) != rec["watched"]:
        return None
    return rec


def replay(config: Path, *, cache: Path | None = None, overrides: list[str] | None = None,
           until: str | None = None, jobs: int = 0) -> dict[str, Any] | None:
    """Run a pipeline whose every stage is a verified cache hit without loading it; its summary, or None.

    None means: take the full path (something changed, an entry is damaged or
    missing, or there is no record). The history, the output folder and the
    summary are those of the full path's run of hits.
    """
    started = time.perf_counter()
    if os.environ.get("PIPE_NO_REPLAY"):
        return None  # asked for the full path (bench/bench_pipeline.py times both)
    try:
        rec = find(config, cache=cache, overrides=overrides, until=until)
    except Exception:  # noqa: BLE001 - no record, an unreadable one, a config that is not YAML: full path
        return None
    if rec is None:
        return None
    from pipeline.cache import Cache
    from pipeline.executors import cap_jobs

    if cap_jobs(jobs)[1] is not None:
        return None  # the full path notes the cut in the run's warnings

    store = Cache(Path(rec["cache"]))
    stages = []
    for sid, stype, key, variant in rec["stages"]:
        t0 = time.perf_counter()
        if not store.has(key) or store.verify(key):
            return None  # the full path quarantines and rebuilds it
        stages.append((sid, stype, key, variant, store.entry(key), time.perf_counter() - t0))
    return _finish(rec, Path(config), store, stages, jobs, started)


def _finish(rec: dict[str, Any], config: Path, store: Any, stages: list, jobs: int,
            started: float) -> dict[str, Any]:
    """What the full path does after a run of hits: history, output folder, summary."""
    from pipeline import output_folder
    from pipeline.executors import cap_jobs, default_jobs
    from pipeline.history import History
    from pipeline.summary import stage_result

    output = Path(rec["output"])
    store.claim()
    history = History(store.root)
    run_id = history.begin(pipeline=rec["pipeline"], config=config, overrides=rec["overrides"],
                           project=project_root(config.resolve().parent))
    summary: dict[str, Any] = {
        "run_id": run_id, "pipeline": rec["pipeline"], "config": str(config), "cache": rec["cache"],
        "output": rec["output"], "jobs": cap_jobs(jobs or default_jobs())[0], "overrides": rec["overrides"], "ok": False,
        "stages": [stage_result(sid, stype, variant, key, entry.dir, entry.manifest, cached=True, seconds=seconds)
                   for sid, stype, key, variant, entry, seconds in stages],
    }
    try:
        def files_of(key: str) -> Path:
            return store.entry_dir(key) / "files"

        with_files = [(sid, key) for sid, _, key, _, entry, _ in stages if os.path.isdir(entry.dir / "files")]
        output_folder.check(output, {sid: files_of(key) for sid, key in with_files}, files_of)
        summary["seconds"] = round(time.perf_counter() - started, 3)
        summary["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
        summary["ok"] = True
        for sid, key in with_files:
            output_folder.link_stage(output, sid, key, files_of(key), files_of)
        output_folder.write_summary(output, summary)
    except BaseException as exc:
        summary["ok"] = False
        summary["error"] = str(exc)
        history.finish(run_id, summary)
        raise
    history.finish(run_id, summary)
    if history.problems:
        summary.setdefault("warnings", []).extend(history.problems)
    return summary
