"""Runs a validated pipeline: plan, cache hit or run, lifecycle hooks, progress, summary.

Loading, saving, caching and hook calls happen only here (kedro's
``_run_node_sequential``: load -> before hook -> run -> after hook -> save);
stage functions stay pure. With ``jobs > 1`` independent branches of the DAG
run at once, side by side in the run's worker processes, and per-item work
inside a stage that runs alone spreads over the same pool
(``pipeline/scheduler.py`` says which runs where); results are identical to a
serial run because every stage is a deterministic function of its inputs and
parameters.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import pickle
import resource
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline import inputs as outside  # the files stages read from outside the cache
from pipeline import output_folder, warm
from pipeline.cache import CACHE_FORMAT, CODE_MEMO, TAG, Cache, damage_message
from pipeline.codehash import code_hash, remembered
from pipeline.config import Pipeline, Ref, StageNode, _hint, project_root
from pipeline.errors import ConfigError, PipeError, Problem, StageError
from pipeline.execute import InputRef, RunContext, StageJob, StageNodeView, execute, run_in_worker
from pipeline.executors import cap_jobs
from pipeline.history import History
from pipeline.plugins import PluginManager
from pipeline.progress import Progress
from pipeline.scheduler import run_dag
from pipeline.summary import stage_result
from pipeline.table import Table
from pipeline.workers import one_blas_thread

#: the key recipe's version: bump when what a key promises changes (2: content hashes, page checksums).
#: Not the layout (``CACHE_FORMAT``, 3): a format-3 entry holds the table a format-2 entry of the same
#: key holds, only kept as parts, so old entries stay hits and are read as they are
KEY_FORMAT = "2"
__all__ = ["CACHE_FORMAT", "KEY_FORMAT", "PlannedStage", "RunContext", "Runner", "canonical_params"]


@dataclass
class PlannedStage:
    stage_id: str
    stage_type: str
    key: str
    cached: bool
    forced: bool = False
    damage: tuple[tuple[str, str], ...] = ()  # what ``plan(verify=True)`` found wrong with the entry

    @property
    def action(self) -> str:
        """``hit``, ``run``, or ``damaged`` (a cached entry that will be quarantined and rebuilt)."""
        if self.forced or not self.cached:
            return "run"
        return "damaged" if self.damage else "hit"


def canonical_params(node: StageNode) -> str:
    return json.dumps(node.params.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))


class Runner:
    """Plans and runs one pipeline against its cache."""

    def __init__(
        self,
        pipeline: Pipeline,
        pm: PluginManager,
        *,
        jobs: int = 1,
        executor: str | None = None,
        executor_options: dict[str, Any] | None = None,
        force: Iterable[str] | None = None,
        until: str | None = None,
        progress: bool = False,
        record: bool = True,
        rehash: bool = False,
    ):
        self.pipeline = pipeline
        self.history = History(pipeline.cache_dir) if record else None
        self.run_id: str | None = None
        self.pm = pipeline.plugin_manager or pm  # the manager holding the config's own plugins
        self.cache = Cache(pipeline.cache_dir)
        self.cache.check_root()  # a folder that is not a cache is refused before anything is read or written
        output_folder.check_place(pipeline.output_dir, pipeline.cache_dir)
        self.jobs, jobs_note = cap_jobs(jobs)
        self.notes = [jobs_note] if jobs_note else []  # the run's own warnings, besides the history's
        # --executor / --scheduler win over the config's ``executor:`` mapping
        configured = dict(getattr(pipeline, "executor", None) or {})
        kind = configured.pop("kind", "process")
        if executor is not None and executor != kind:
            configured = {}
        self.executor_name = executor or kind
        self.executor_options = {**configured, **(executor_options or {})}
        self.force = set(force or ())
        # hash the content of every cached stage's input files and rerun those that changed (pipeline/inputs.py)
        self.rehash = rehash or getattr(pipeline, "inputs", "stat") == "hash"
        self.unavailable: dict[str, str] = {}  # stage id -> why its outside inputs could not be fingerprinted
        self._rehashed: dict[str, str] = {}  # stage id -> why --rehash reruns it
        self.until = until
        self.progress_ui = Progress(enabled=progress)
        self._tables: dict[tuple[str, str], Table] = {}
        self._keys: dict[str, str] = {}  # stage id -> cache key, fixed when a run is planned
        self._trusted: set[str] = set()  # keys verified or written during this run: loaded unchecked
        self._lock = threading.Lock()
        problems = []
        known = list(pipeline.stages) + list(pipeline.variants)
        for sid in sorted(self.force - {"*"}):
            if not pipeline.resolve(sid):
                problems.append(Problem(f"--force names unknown stage {sid!r}{_hint(sid, known)}",
                                        str(pipeline.path)))
        if until is not None and not pipeline.resolve(until):
            problems.append(Problem(f"--until names unknown stage {until!r}{_hint(until, known)}",
                                    str(pipeline.path)))
        if problems:
            raise ConfigError(problems)

    # -- planning -----------------------------------------------------------
    def selected(self) -> list[str]:
        if self.until is None:
            return list(self.pipeline.order)
        keep = self.pipeline.upstream_closure(self.until)
        return [s for s in self.pipeline.order if s in keep]

    def plan(self, verify: bool = False) -> list[PlannedStage]:
        """The stages to run or reuse; ``verify`` hashes every cached entry (as a run will) to flag damage."""
        keys: dict[str, str] = {}
        forced: set[str] = set()
        if "*" in self.force:
            forced = set(self.pipeline.stages)
        else:
            for sid in self.force:
                forced |= {sid} | self.pipeline.downstream(sid)
        plan = []
        # parsing the stages' sources is most of a key's cost: remembered beside a cache that exists
        # (a first run, a dry run on a new folder, writes nothing there)
        tagged = (self.cache.root / TAG).is_file()
        with remembered(self.cache.root / CODE_MEMO) if tagged else contextlib.nullcontext():
            for sid in self.selected():
                node = self.pipeline.stages[sid]
                keys[sid] = self.stage_key(node, keys)
                cached = self.cache.present(keys[sid])
                if self.rehash and cached and sid not in forced and (why := self._inputs_changed(node, keys[sid])):
                    self._rehashed[sid] = why
                    forced |= {sid} | self.pipeline.downstream(sid)
                damage = tuple(self.cache.verify(keys[sid])) if verify and cached and sid not in forced else ()
                plan.append(PlannedStage(sid, node.type, keys[sid], cached, sid in forced, damage))
        return plan

    def stage_key(self, node: StageNode, upstream_keys: dict[str, str]) -> str:
        def ref_key(ref: Ref) -> str:
            return f"{upstream_keys[ref.stage]}:{ref.output}"

        inputs = {
            name: [ref_key(r) for r in bound] if isinstance(bound, list) else ref_key(bound)
            for name, bound in sorted(node.inputs.items())
        }
        external = ""
        if node.spec.fingerprint is not None:
            try:
                external = node.spec.fingerprint(node.params)
            except PipeError as exc:  # e.g. no files match: the stage runs and reports it
                external = f"unavailable: {exc}"
                self.unavailable[node.id] = str(exc)
        recipe = {
            "format": KEY_FORMAT,
            "external": external,
            "type": node.type,
            "version": node.spec.version,
            "code": code_hash(node.spec),
            "params": canonical_params(node),
            "inputs": inputs,
        }
        return hashlib.sha256(json.dumps(recipe, sort_keys=True).encode()).hexdigest()[:32]

    def _inputs_changed(self, node: StageNode, key: str) -> str | None:
        """Why ``--rehash`` reruns a cached stage (its input files' content changed), or None."""
        if node.spec.input_files is None:
            return None
        try:
            recorded = self.cache.entry(key).manifest.get(outside.FIELD)
        except PipeError:
            return None  # a damaged entry: the run finds it, quarantines and rebuilds it anyway
        return outside.changed(recorded, outside.of_stage(node.spec, node.params))

    # -- running ------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Run the plan; the run is recorded in the cache's history (``pipe runs``) from start to end."""
        self.cache.claim()
        if self.history is None:
            return self._run()
        path = Path(self.pipeline.path) if self.pipeline.path else None
        self.run_id = self.history.begin(pipeline=self.pipeline.name, config=path or Path("<config>"),
                                         overrides=dict(self.pipeline.overrides),
                                         project=project_root(path.resolve().parent) if path else None)
        try:
            summary = self._run()
        except PipeError as exc:
            self.history.finish(self.run_id, getattr(exc, "summary", None) or {"ok": False, "error": str(exc)})
            self._history_warnings(getattr(exc, "summary", None))
            raise
        except BaseException as exc:  # Ctrl-C, a crash in the engine: the run did not end normally
            self.history.finish(self.run_id, getattr(exc, "summary", None) or {"ok": False, "error": repr(exc)},
                                status="interrupted" if isinstance(exc, KeyboardInterrupt) else "failed")
            raise
        self.history.finish(self.run_id, summary)
        self._history_warnings(summary)
        warm.record(self, summary)  # the next unchanged run can replay it without loading plugins
        return summary

    def _history_warnings(self, summary: dict[str, Any] | None) -> None:
        """The history's problems (damaged file set aside, not writable) as the run's own warnings."""
        if self.history is not None and self.history.problems and isinstance(summary, dict):
            summary.setdefault("warnings", []).extend(self.history.problems)

    def _run(self) -> dict[str, Any]:
        started = time.perf_counter()
        plan = self.plan()
        self._keys = {p.stage_id: p.key for p in plan}
        by_id = {p.stage_id: p for p in plan}
        summary: dict[str, Any] = {
            "run_id": self.run_id,
            "pipeline": self.pipeline.name,
            "config": str(self.pipeline.path),
            "cache": str(self.pipeline.cache_dir),
            "output": str(self.pipeline.output_dir),
            "jobs": self.jobs,
            "overrides": dict(self.pipeline.overrides),  # always there ({} without --set): summary["overrides"]
            "ok": False,
            "stages": [],
            **({"warnings": list(self.notes)} if self.notes else {}),
        }
        results: dict[str, dict[str, Any]] = {}
        # refuse a foreign output folder before anything runs (stages that run are checked when linked)
        output_folder.check(self.pipeline.output_dir, {
            p.stage_id: files for p in plan if p.action == "hit" and os.path.isdir(files := self._files_of(p.key))},
            self._files_of)
        self.pm.hook.pipe_before_run(pipeline=self.pipeline, plan=plan)
        factory = self.pm.executors().get(self.executor_name)
        if factory is None:
            raise ConfigError(f"unknown executor {self.executor_name!r}; known: {', '.join(self.pm.executors())}")
        if any(p.action != "hit" for p in plan):
            executor = factory(self.jobs, **self.executor_options)
        else:  # all cached: no pool, no cluster, no imports of either
            executor = self.pm.executors()["serial"](1)
        error: BaseException | None = None
        try:
            if hasattr(executor, "prepare"):
                executor.prepare(self.cache.root)
            # one BLAS thread: the bytes do not depend on cores or executor. Set here, in the main
            # thread: OpenBLAS ignored the limit when threadpoolctl set it from a stage's thread
            with self.progress_ui, one_blas_thread():
                computes = {p.stage_id for p in plan if p.action != "hit"}
                upstream = {sid: self.pipeline.stages[sid].upstream for sid in by_id}
                results, error = run_dag([p.stage_id for p in plan], upstream, computes, self.jobs,
                                         lambda sid, in_worker: self._stage(by_id[sid], executor, in_worker),
                                         lambda sid, exc: self._failed(by_id[sid], exc))
        finally:
            executor.close()
        for p in plan:
            results.setdefault(p.stage_id, {"id": p.stage_id, "type": p.stage_type, "status": "skipped",
                                            "key": p.key})
        summary["stages"] = [results[p.stage_id] for p in plan]
        summary["seconds"] = round(time.perf_counter() - started, 3)
        summary["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
        summary["ok"] = error is None
        if error is not None:
            summary["error"] = str(error)
        else:
            self._materialise(plan)
            output_folder.write_summary(self.pipeline.output_dir, summary)
        self.pm.hook.pipe_after_run(pipeline=self.pipeline, summary=summary)
        if error is not None:
            error.summary = summary  # type: ignore[attr-defined]  (the CLI prints it with --json)
            raise error
        return summary

    def _failed(self, p: PlannedStage, exc: BaseException) -> dict[str, Any]:
        return {"id": p.stage_id, "type": p.stage_type, "status": "failed", "key": p.key,
                "error": str(exc)}

    def _load(self, ref: Ref, keys: dict[str, str], lazy: bool = False) -> Table:
        if lazy:  # a scan of the stored file: cheap, not kept
            key = keys[ref.stage]
            scanned = self.cache.scan(key, ref.output, verify=key not in self._trusted)
            return dataclasses.replace(scanned, source=str(ref))
        k = (ref.stage, ref.output)
        with self._lock:
            if k not in self._tables:
                key = keys[ref.stage]
                loaded = self.cache.load(key, ref.output, verify=key not in self._trusted)
                variant = dict(self.pipeline.stages[ref.stage].variant)
                self._tables[k] = dataclasses.replace(loaded, source=str(ref), variant=variant)
            return self._tables[k]

    def _stage(self, p: PlannedStage, executor, in_worker: bool = False) -> dict[str, Any]:
        node = self.pipeline.stages[p.stage_id]
        keys = self._keys
        t0 = time.perf_counter()
        cached = p.cached and not p.forced
        damage = self._check_hit(p) if cached else None
        cached = cached and damage is None
        self.pm.hook.pipe_before_stage(stage_id=p.stage_id, stage_type=p.stage_type, params=node.params,
                                       cached=cached)
        if not cached:
            with self.cache.lock(p.key):
                if self.cache.has(p.key) and not p.forced:
                    cached = True  # a concurrent run built it while we waited
                else:
                    self._execute(node, p, keys, executor, in_worker)
        self._trusted.add(p.key)
        entry = self.cache.entry(p.key)
        rehashed = [f"--rehash: {self._rehashed[p.stage_id]}; recomputed"] if p.stage_id in self._rehashed else []
        result = stage_result(p.stage_id, p.stage_type, node.variant, p.key, entry.dir, entry.manifest,
                              cached=cached, seconds=time.perf_counter() - t0, damage=damage, notes=rehashed)
        self.pm.hook.pipe_after_stage(stage_id=p.stage_id, stage_type=p.stage_type, result=result)
        return result

    def _check_hit(self, p: PlannedStage) -> str | None:
        """Verify a cache hit's entry (every file's content hash); a damaged one is quarantined.

        Returns None for an intact entry, else the warning to report ("" when a
        concurrent run moved it aside first); the stage then runs as a miss.
        Checked under the key's lock, so two runs never quarantine each other's
        fresh rebuild.
        """
        with self.cache.lock(p.key, reading=True):  # unlocked on a read-only cache: it serves, never quarantines
            if not self.cache.present(p.key):
                return ""
            problems = self.cache.verify(p.key)
            if not problems:
                return None
            where = self.cache.quarantine(p.key, problems)
        moved = f"moved to {where}" if where else "already moved aside by another run"
        what = f"entry {p.key[:12]} (stage {p.stage_id}, {p.stage_type})"
        return f"{damage_message(what, problems)}; {moved}; recomputed"

    def _execute(self, node: StageNode, p: PlannedStage, keys: dict[str, str], executor, in_worker: bool) -> None:
        """Run the stage and commit its entry: here, or in a worker when another stage holds the driver."""
        job = self._job(node, p, keys)
        remote = in_worker and hasattr(executor, "submit") and _pickles(job)
        with self.progress_ui.stage(node.id, node.type):
            if remote:
                failure = executor.submit(run_in_worker, job).result()
            else:
                failure = execute(job, self.cache, self._load_input, executor, self.progress_ui)
        if failure is not None:
            exc = failure.error
            self.pm.hook.pipe_on_stage_error(stage_id=node.id, stage_type=node.type, error=exc)
            err = StageError(node.id, node.type, exc)
            if not isinstance(exc, PipeError):
                err.traceback = failure.traceback  # type: ignore[attr-defined]
            raise err from exc

    def _job(self, node: StageNode, p: PlannedStage, keys: dict[str, str]) -> StageJob:
        """What running ``node`` needs, picklable: its inputs by key, the manifest's fields."""
        partition = node.spec.partition
        lazy = {i.name for i in node.spec.input_specs if i.lazy} | ({partition.input} if partition else set())

        def ref(r: Ref, name: str) -> InputRef:
            key = keys[r.stage]
            return InputRef(str(r), r.stage, r.output, key, name in lazy, key not in self._trusted,
                            dict(self.pipeline.stages[r.stage].variant))

        inputs = {name: [ref(r, name) for r in bound] if isinstance(bound, list) else ref(bound, name)
                  for name, bound in node.inputs.items()}
        manifest = {
            "stage_id": node.id,
            "type": node.type,
            "version": node.spec.version,
            "plugin": node.spec.plugin,
            "pipeline": self.pipeline.name,
            "config": str(self.pipeline.path),
            "params": json.loads(canonical_params(node)),
            "inputs": {n: [str(r) for r in b] if isinstance(b, list) else str(b) for n, b in node.inputs.items()},
        }
        # on request only (it reads every input file once more): before the stage reads them, so an edit during
        # the run is seen by the next --rehash
        if self.rehash:
            manifest[outside.FIELD] = outside.of_stage(node.spec, node.params)
        view = StageNodeView(node.id, node.type, node.spec, node.params)
        return StageJob(view, inputs, self.cache.root, p.key, manifest, p.forced)

    def _load_input(self, ref: InputRef) -> Table:
        return self._load(Ref(ref.stage, ref.output), {ref.stage: ref.key}, ref.lazy)

    def _materialise(self, plan: list[PlannedStage]) -> None:
        """Link the files stages produced into the run's output folder, for users to open.

        Only files the tool wrote there are replaced or removed (``pipeline/output_folder.py``).
        """
        for p in plan:
            entry_files = self._files_of(p.key)
            if os.path.isdir(entry_files):
                output_folder.link_stage(self.pipeline.output_dir, p.stage_id, p.key, entry_files, self._files_of)

    def _files_of(self, key: str) -> Path:
        """The folder of the files entry ``key``'s stage wrote (the output folder links them)."""
        return self.cache.entry_dir(key) / "files"


def _pickles(job: StageJob) -> bool:
    """Whether ``job`` can go to a worker process (a stage function defined inside a test cannot)."""
    try:
        pickle.dumps(job)
    except Exception:  # noqa: BLE001 - pickle raises many types; any means: run it here
        return False
    return True
