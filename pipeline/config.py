"""YAML pipeline files -> a validated ``Pipeline``: stage ids, typed params, DAG edges.

Everything is checked before anything runs and every problem is reported at
once, each with ``file:line:column`` and the stage id: unknown stage types
(with a "did you mean"), unknown or mistyped parameters, missing or cyclic
inputs, plugins that fail to import.

File shape::

    name: door_simplified
    cache: datasets/cache          # optional
    output: datasets/runs/door     # optional
    plugins: [my_plugin.py]        # optional: dotted module names or .py paths
    vars: {seed: 1}                # optional: reused as "${seed}" in stage params
    stages:
      - id: runs
        uses: scitos.simulate
        with: {episodes: 23, seed: "${seed}"}
      - id: logs
        uses: ingest.mcap
        inputs: [runs]             # or a mapping {files: runs.logs}
      - id: model
        uses: narmax.ope
        matrix: {criterion: [aic, bic]}  # optional: one stage per combination (pipeline.matrix)

A pipeline may also come as a dict of the same shape (``pipeline_from_dict``)
and take command-line overrides (``pipeline.overrides``).
"""

from __future__ import annotations

import difflib
import graphlib
import itertools
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from pipeline import matrix as matrix_
from pipeline.errors import ConfigError, PipeError, Problem
from pipeline.graph import Pipeline, Ref, StageNode
from pipeline.overrides import apply_overrides, param_path, parse_overrides
from pipeline.plugins import PluginManager
from pipeline.project import ROOT_MARKERS, locations, project_root  # noqa: F401 - re-exported: their old home
from pipeline.stage import Input, Params, StageSpec
from pipeline.yamlpos import Marks, load_yaml, read_config

TOP_KEYS = ("name", "description", "cache", "output", "inputs", "plugins", "vars", "executor", "stages")
INPUT_MODES = ("stat", "hash")  # pipeline/inputs.py: key outside files by stat, or also check their content
STAGE_KEYS = ("id", "uses", "inputs", "with", "matrix", "description")
ID_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
# a stage id names its folder in the output folder, and a name the default output folder
# (datasets/runs/<name>): both stay well inside the 255 bytes a file name may have, with room for
# the temporary names beside them (issue 29, weak 7 and 8)
MAX_ID = 100
MAX_EXPANDED_ID = 200  # a swept stage's variant ids add the swept values to the id
MAX_NAME = 100
VAR_RE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")


def _hint(word: str, choices: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


class _Collector:
    def __init__(self, file: str, marks: Marks, key_marks: Marks):
        self.file, self.marks, self.key_marks = file, marks, key_marks
        self.problems: list[Problem] = []
        self.labels: dict[tuple, str] = {}  # paths written by overrides -> '--set ...'
        #: parameter paths a matrix sets -> (the matrix key's path, index of the value being validated)
        self.alias: dict[tuple, tuple[tuple, int]] = {}

    def _redirect(self, path: tuple, key: bool = False) -> tuple[str | None, tuple]:
        for n in range(len(path), 0, -1):
            if path[:n] in self.alias:
                target, index = self.alias[path[:n]]
                at_key = key and n == len(path)  # an unknown parameter: point at the matrix key
                path = target + (() if at_key else (index,)) + path[n:]
                break
        for written, label in self.labels.items():
            # the problem is inside what the override wrote, or on the parameter it wrote into
            if path[: len(written)] == written or (len(path) > 3 and written[: len(path)] == path):
                return label, path
        return None, path

    def add(self, message: str, path: tuple = (), stage: str | None = None, key: bool = False) -> None:
        label, path = self._redirect(path, key)
        if label is not None:
            problem = Problem(message, label, None, None, stage)
            if problem not in self.problems:
                self.problems.append(problem)
            return
        pos = None
        if key:
            pos = self.key_marks.get(path)
        probe = path
        while pos is None:
            pos = self.marks.get(probe)
            if not probe:
                break
            probe = probe[:-1]
        line, column = pos if pos else (None, None)
        problem = Problem(message, self.file, line, column, stage)
        if problem not in self.problems:  # each combination of a matrix would repeat it
            self.problems.append(problem)


def _shorten(text: str, limit: int = 200) -> str:
    """``text`` cut to its first ``limit`` characters, saying how long it was (a config may hold megabytes)."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text):,} characters)"


def _type_name(value: Any) -> str:
    return {str: "a string", int: "an integer", float: "a number", bool: "a boolean", list: "a list",
            dict: "a mapping", type(None): "null"}.get(type(value), type(value).__name__)


def _substitute(value: Any, variables: Mapping[str, Any], on_missing) -> Any:
    """Replace ``${name}`` references: a whole-string reference keeps the variable's type."""
    if isinstance(value, str):
        whole = VAR_RE.fullmatch(value)
        if whole:
            name = whole.group(1)
            if name not in variables:
                on_missing(name)
                return value
            return variables[name]

        def repl(m: re.Match) -> str:
            if m.group(1) not in variables:
                on_missing(m.group(1))
                return m.group(0)
            return str(variables[m.group(1)])

        return VAR_RE.sub(repl, value)
    if isinstance(value, list):
        return [_substitute(v, variables, on_missing) for v in value]
    if isinstance(value, dict):
        return {k: _substitute(v, variables, on_missing) for k, v in value.items()}
    return value


def _validate_params(spec: StageSpec, raw: dict, path: tuple, stage_id: str, c: _Collector) -> Params | None:
    try:
        return spec.params.model_validate(raw)
    except ValidationError as exc:
        fields = list(spec.params.model_fields)
        for err in exc.errors():
            loc = param_path(err["loc"], raw, err["type"])  # without pydantic's union tags
            name = ".".join(str(p) for p in loc) or "(parameters)"
            kind = err["type"]
            tags = [p for p in err["loc"] if isinstance(p, str) and p not in loc]  # union members tried
            if kind == "extra_forbidden" and tags:  # a member of a discriminated union: name it (a method)
                c.add(f"unknown parameter {name!r}: {tags[-1]!r} does not take it", path + loc, stage_id, key=True)
            elif kind == "extra_forbidden":
                known = ", ".join(fields) or "none"
                msg = f"unknown parameter {name!r}{_hint(loc[-1], fields)}; {spec.name} takes: {known}"
                c.add(msg, path + loc, stage_id, key=True)
            elif kind == "missing":
                c.add(f"missing required parameter {name!r} of {spec.name}", path, stage_id)
            else:
                got = err.get("input")
                detail = _shorten(err["msg"], 400)
                got_txt = f"; got {_type_name(got)} {_shorten(repr(got))}" if not isinstance(got, dict | list) else ""
                c.add(f"parameter {name!r}: {detail}{got_txt}", path + loc, stage_id)
    except PipeError as exc:
        c.add(f"parameters: {exc}", path, stage_id)
    except Exception as exc:  # a validator of a third-party plugin misbehaving
        c.add(f"parameters could not be validated: {type(exc).__name__}: {exc}", path, stage_id)
    return None


def _parse_ref(text: Any, path: tuple, stage_id: str, c: _Collector) -> tuple[str, str | None] | None:
    if not isinstance(text, str) or not text:
        c.add(f"an input must name an upstream stage ('stage' or 'stage.output'), got {text!r}", path, stage_id)
        return None
    stage, output = matrix_.split_ref(text)
    return stage, (output or None)


MAX_VARIANTS = 1000  # combinations of one matrix; far beyond that is a typo, not a sweep


def _check_matrix(grid: Any, with_: dict, spath: tuple, sid: str, c: _Collector) -> list[dict] | None:
    """The combinations of a stage's ``matrix``, or None (with problems added) when it is malformed."""
    mpath = spath + ("matrix",)
    if not isinstance(grid, dict) or not grid:
        c.add(f"'matrix' must be a mapping of parameters to lists of values, got {_type_name(grid)}", mpath, sid)
        return None
    ok = True
    for key, values in grid.items():
        if not isinstance(key, str) or not key:
            c.add(f"a matrix key must be a parameter name, got {key!r}", mpath, sid)
            ok = False
        elif not isinstance(values, list) or not values:
            c.add(f"matrix {key!r} must be a non-empty list of values, got {_type_name(values)}",
                  mpath + (key,), sid)
            ok = False
        elif _has_dotted(with_, key):
            c.add(f"parameter {key!r} is set in both 'with' and 'matrix'; keep one", mpath + (key,), sid,
                  key=True)
            ok = False
    if not ok:
        return None
    count = 1
    for values in grid.values():
        count *= len(values)
    if count > MAX_VARIANTS:
        c.add(f"'matrix' expands to {count} stages, more than {MAX_VARIANTS}", mpath, sid)
        return None
    return matrix_.combinations(grid)


def _has_dotted(mapping: Any, dotted: str) -> bool:
    for key in dotted.split("."):
        if not isinstance(mapping, dict) or key not in mapping:
            return False
        mapping = mapping[key]
    return True


def _stage_params(spec: StageSpec, raw: dict, with_: dict, variables: Mapping[str, Any], spath: tuple,
                  sid: str, c: _Collector) -> tuple[Params | None, list[tuple[dict, Params]] | None]:
    """A stage's validated params and, for a stage with a ``matrix``, every combination's."""
    undefined: list[str] = []
    substituted = _substitute(with_, variables, undefined.append)
    grid = raw.get("matrix")
    combos: list[dict] | None = [{}]
    if grid is not None:
        grid = _substitute(grid, variables, undefined.append)
        combos = _check_matrix(grid, with_, spath, sid, c)
    for var in dict.fromkeys(undefined):
        c.add(f"undefined variable ${{{var}}}{_hint(var, list(variables))}; define it under 'vars'",
              spath + ("with",), sid)
    if undefined or combos is None:
        return None, None
    if grid is None:
        return _validate_params(spec, substituted, spath + ("with",), sid, c), None
    sweep: list[tuple[dict, Params]] = []
    for combo, indexes in zip(combos, itertools.product(*(range(len(v)) for v in grid.values())), strict=True):
        for key, i in zip(grid, indexes, strict=True):  # problems point at the value being tried
            c.alias[spath + ("with", *key.split("."))] = (spath + ("matrix", key), i)
        merged = substituted
        for key, value in combo.items():
            merged = matrix_.set_dotted(merged, key, value)
        params = _validate_params(spec, merged, spath + ("with",), sid, c)
        if params is not None:
            sweep.append((combo, params))
    if len(sweep) < len(combos) or not _distinct_variants(grid, sweep, spath, sid, c):
        return None, None
    return sweep[0][1], sweep


def _distinct_variants(grid: dict, sweep: list[tuple[dict, Params]], spath: tuple, sid: str, c: _Collector) -> bool:
    """False (with a problem at the later value) when two combinations validate to the same parameters.

    Such values (``[1, "1"]`` for an integer, ``[2, 2.0]``) are one variant listed twice: they would
    share a cache key and an id. Compared as the cache key compares them (``runner.canonical_params``).
    """
    seen: dict[str, tuple[int, ...]] = {}
    ok = True
    for (_, params), index in zip(sweep, itertools.product(*(range(len(v)) for v in grid.values())), strict=True):
        typed = json.dumps(params.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
        if typed not in seen:
            seen[typed] = index
            continue
        first = seen[typed]
        name, i, j = next((k, a, b) for k, a, b in zip(grid, first, index, strict=True) if a != b)
        c.add(f"matrix {name!r} lists one value twice: {grid[name][i]!r} (item {i + 1}) and {grid[name][j]!r} "
              f"(item {j + 1}) are the same parameter value once validated; keep one", spath + ("matrix", name, j), sid)
        ok = False
    return ok


def load_pipeline(path: str | Path, pm: PluginManager, *, cache_dir: str | Path | None = None,
                  overrides: Mapping[str, Any] | list[str] | None = None) -> Pipeline:
    """Read, validate and bind a pipeline file. Raises ``ConfigError`` listing every problem.

    ``overrides`` are ``STAGE.PARAM=VALUE`` strings (or a mapping) applied
    before validation, see ``pipeline.overrides``.
    """
    path = Path(path)
    file = str(path)
    doc, marks, key_marks = load_yaml(read_config(path), file)
    return _build_pipeline(doc, _Collector(file, marks, key_marks), path, path.resolve().parent, pm,
                           cache_dir, overrides)


def pipeline_from_dict(doc: Mapping[str, Any], pm: PluginManager, *, base_dir: str | Path | None = None,
                       cache_dir: str | Path | None = None,
                       overrides: Mapping[str, Any] | list[str] | None = None) -> Pipeline:
    """Validate and bind a pipeline given as a dict of the YAML file's shape.

    Relative paths (plugins, cache) resolve against ``base_dir`` (default: the
    current folder). Problems name the place as ``<dict>`` with no line.
    """
    if not isinstance(doc, Mapping):
        raise ConfigError(f"a pipeline must be a mapping with 'name' and 'stages', got {_type_name(doc)}")
    base = Path(base_dir or Path.cwd()).resolve()
    doc = matrix_.deep_copy(dict(doc))  # overrides edit it; the caller's dict stays as it was
    return _build_pipeline(doc, _Collector("<dict>", {}, {}), Path("<dict>"), base, pm, cache_dir, overrides)


@dataclass(frozen=True)
class RawInputs:
    """A stage's ``inputs:`` as written, where it is, and the stage's spec (None for an unknown type)."""

    raw: Any
    path: tuple
    spec: StageSpec | None
    type: str


def _read_stages(raw_stages: list, registry: Mapping[str, StageSpec], variables: Mapping[str, Any],
                 c: _Collector) -> tuple[dict[str, StageNode], dict[str, list[tuple[dict, Params]]],
                                         dict[str, RawInputs]]:
    """Pass 1: ids, types and params of every stage; (nodes, matrix sweeps, raw inputs by stage id).

    A stage whose params are wrong gets no node, but its raw inputs are kept
    (with its spec, when its type is known) so that pass 2 still checks them.
    """
    nodes: dict[str, StageNode] = {}
    sweeps: dict[str, list[tuple[dict, Params]]] = {}
    raw_inputs: dict[str, RawInputs] = {}
    for i, raw in enumerate(raw_stages):
        spath = ("stages", i)
        if not isinstance(raw, dict):
            c.add(f"a stage must be a mapping with 'id' and 'uses', got {_type_name(raw)}", spath)
            continue
        sid = raw.get("id")
        label = sid if isinstance(sid, str) else f"#{i + 1}"
        for key in raw:
            if key not in STAGE_KEYS:
                c.add(f"unknown stage key {key!r}{_hint(key, STAGE_KEYS)}; allowed: {', '.join(STAGE_KEYS)}",
                      spath + (key,), label, key=True)
        if not isinstance(sid, str) or not ID_RE.match(sid):
            c.add(f"stage 'id' is required and must be a name like 'v_model' (letters, digits, _ and -), "
                  f"got {_shorten(repr(sid))}", spath + ("id",) if "id" in raw else spath, _shorten(label, 40))
            continue
        if len(sid) > MAX_ID:
            c.add(f"stage 'id' has {len(sid)} characters, at most {MAX_ID}: it names the stage's folder in the "
                  "output folder", spath + ("id",), _shorten(sid, 40))
            continue
        if sid in nodes or sid in raw_inputs:
            c.add(f"duplicate stage id {sid!r}", spath + ("id",), sid)
            continue
        uses = raw.get("uses")
        spec = registry.get(uses) if isinstance(uses, str) else None
        if spec is None:
            if not isinstance(uses, str):
                c.add("stage 'uses' is required: a registered stage type such as 'ingest.mcap'",
                      spath + ("uses",) if "uses" in raw else spath, sid)
            else:
                c.add(f"unknown stage type {uses!r}{_hint(uses, sorted(registry))}; "
                      f"'pipe stages' lists the registered types", spath + ("uses",), sid)
            raw_inputs[sid] = RawInputs(raw.get("inputs"), spath + ("inputs",), None, str(uses))
            continue
        with_ = raw.get("with") or {}
        if not isinstance(with_, dict):
            c.add(f"'with' must be a mapping of parameters, got {_type_name(with_)}", spath + ("with",), sid)
            with_ = {}
        params, sweep = _stage_params(spec, raw, with_, variables, spath, sid, c)
        if sweep:
            sweeps[sid] = sweep
        line, column = c.marks.get(spath, (None, None))
        description = raw.get("description") or ""
        if params is not None:
            nodes[sid] = StageNode(sid, uses, spec, params, {}, line, column, str(description))
        raw_inputs[sid] = RawInputs(raw.get("inputs"), spath + ("inputs",), spec, uses)
    return nodes, sweeps, raw_inputs


def _order(nodes: dict[str, StageNode], known_ids: list[str], c: _Collector) -> list[str]:
    """Pass 3: a topological order (file order among ready stages); a cycle is a problem."""
    order: list[str] = []
    graph = {sid: [u for u in n.upstream if u in nodes] for sid, n in nodes.items()}
    try:
        ts = graphlib.TopologicalSorter(graph)
        ts.prepare()
        position = {sid: i for i, sid in enumerate(nodes)}
        while ts.is_active():
            ready = sorted(ts.get_ready(), key=position.__getitem__)
            order.extend(ready)
            ts.done(*ready)
    except graphlib.CycleError as exc:
        cycle = exc.args[1]
        first = cycle[0]
        c.add("inputs form a cycle: " + " -> ".join(cycle), ("stages", known_ids.index(first), "inputs"), first)
    return order


def _build_pipeline(doc: Any, c: _Collector, path: Path, base_dir: Path, pm: PluginManager,
                    cache_dir: str | Path | None, overrides: Mapping[str, Any] | list[str] | None) -> Pipeline:
    """Validate ``doc`` in passes that each add every problem they find, then bind and expand it."""
    if not isinstance(doc, dict):
        c.add(f"a pipeline file must be a mapping with 'name' and 'stages', got {_type_name(doc)}")
        raise ConfigError(c.problems)
    parsed, problems = parse_overrides(overrides)
    written, more = apply_overrides(doc, parsed)
    c.problems += problems + more
    c.labels.update(written)
    name = _check_top(doc, path, c)
    pm, loaded = _register_plugins(doc, base_dir, pm, c)
    try:
        registry = pm.stages
    except PipeError as exc:
        c.add(str(exc), ("plugins",) if isinstance(doc.get("plugins"), list) and doc["plugins"] else ())
        raise ConfigError(c.problems) from None
    variables = doc.get("vars") or {}
    if not isinstance(variables, dict):
        c.add(f"'vars' must be a mapping of names to values, got {_type_name(variables)}", ("vars",))
        variables = {}

    nodes, sweeps, raw_inputs = _read_stages(_stage_list(doc, c), registry, variables, c)  # pass 1
    _bind_all(nodes, raw_inputs, c)  # pass 2
    order = _order(nodes, list(raw_inputs), c)  # pass 3
    if c.problems:
        raise ConfigError(c.problems)
    known = list(raw_inputs)
    nodes, order, variants = matrix_.expand(nodes, order, sweeps, on_collision=lambda sid, vid: c.add(
        f"two variants share the id {vid!r}: their values have the same text in ids; write one differently",
        ("stages", known.index(sid), "matrix") if sid in sweeps else ("stages", known.index(sid)), sid))
    _check_expanded_ids(nodes, c)
    if c.problems:
        raise ConfigError(c.problems)
    cache, output = locations(doc, name, project_root(base_dir), cache_dir)
    return Pipeline(name, path, cache, output, nodes, order, loaded, str(doc.get("description") or ""),
                    variants, {".".join(o.keys): o.value for o in parsed},
                    executor=_executor(doc, c), plugin_manager=pm, inputs=_inputs_mode(doc, c))


def _inputs_mode(doc: dict, c: _Collector) -> str:
    """``inputs: stat`` (the default) or ``inputs: hash`` (check outside files' content on every run)."""
    mode = doc.get("inputs", "stat")
    if mode not in INPUT_MODES:
        c.add(f"'inputs' must be one of {', '.join(INPUT_MODES)}, got {_shorten(repr(mode))}", ("inputs",))
        raise ConfigError(c.problems)
    return mode


def _check_top(doc: dict, path: Path, c: _Collector) -> str:
    """Unknown top-level keys and the pipeline's name (the file's stem when missing)."""
    for key in doc:
        if key not in TOP_KEYS:
            c.add(f"unknown top-level key {key!r}{_hint(key, TOP_KEYS)}; allowed: {', '.join(TOP_KEYS)}",
                  (key,), key=True)
    name = doc.get("name")
    if not isinstance(name, str) or not name.strip():
        c.add("'name' is required and must be a non-empty string", ("name",) if "name" in doc else ())
        return path.stem
    problem = _name_problem(name)
    if problem:
        c.add(f"'name' {problem}, got {_shorten(repr(name))}: it names the default output folder "
              "datasets/runs/<name>", ("name",))
        return path.stem
    return name


def _name_problem(name: str) -> str | None:
    """Why ``name`` cannot be one folder's name inside ``datasets/runs``; None if it can."""
    if len(name) > MAX_NAME:
        return f"has {len(name)} characters, at most {MAX_NAME}"
    if name in (".", "..") or any(ch in name for ch in "/\\\0") or name != name.strip():
        return "must be a plain name (no '/', '\\', NUL, surrounding spaces, and not '.' or '..')"
    return None


def _check_expanded_ids(nodes: Mapping[str, StageNode], c: _Collector) -> None:
    """Variant ids of swept stages (the id plus the swept values) must fit a folder name too."""
    for sid, node in nodes.items():
        if len(sid.encode()) > MAX_EXPANDED_ID:
            c.problems.append(Problem(
                f"stage id {_shorten(sid, 60)!r} (a variant of {node.base or sid!r}) has {len(sid.encode())} "
                f"bytes, at most {MAX_EXPANDED_ID}: it names the stage's folder in the output folder; shorten the "
                "id or the swept values", c.file, node.line, node.column, node.base or sid))


def _register_plugins(doc: dict, base_dir: Path, pm: PluginManager, c: _Collector
                      ) -> tuple[PluginManager, list[str]]:
    """The manager this pipeline validates and runs with, and the names of the config's plugins.

    A config naming plugins gets a manager of its own, derived from ``pm``
    with them added: ``pm`` is left as it was, so loading this config never
    changes how another one validates.
    """
    refs = doc.get("plugins") or []
    if not isinstance(refs, list):
        c.add(f"'plugins' must be a list of module names or .py paths, got {_type_name(refs)}", ("plugins",))
        return pm, []
    if refs:
        pm = pm.derive()
    loaded: list[str] = []
    for i, ref in enumerate(refs):
        if not isinstance(ref, str):
            c.add(f"a plugin must be a module name or a .py path, got {_type_name(ref)}", ("plugins", i))
            continue
        try:
            loaded.append(pm.register_module(ref, base_dir))
        except PipeError as exc:
            c.add(str(exc), ("plugins", i))
    return pm, loaded


def _stage_list(doc: dict, c: _Collector) -> list:
    raw_stages = doc.get("stages")
    if raw_stages is None:
        c.add("'stages' is required: a list of stages, each with 'id' and 'uses'")
        return []
    if not isinstance(raw_stages, list):
        c.add(f"'stages' must be a list, got {_type_name(raw_stages)}", ("stages",))
        return []
    if not raw_stages:
        c.add("'stages' is empty: a pipeline needs at least one stage", ("stages",))
    return raw_stages


def _bind_all(nodes: dict[str, StageNode], raw_inputs: dict[str, RawInputs], c: _Collector) -> None:
    """Pass 2: bind every stage's inputs to its declared input names, and check what its params name.

    Stages that failed pass 1 are checked too, so that a bad input reference
    is reported together with their other problems, not after they are fixed.
    """
    known_ids = list(raw_inputs)
    for sid, raw in raw_inputs.items():
        if sid in nodes:
            _bind_inputs(nodes[sid], raw.raw, raw.path, nodes, known_ids, c)
        elif raw.spec is not None:  # known type, wrong params: bind a stand-in node only for its problems
            stand_in = StageNode(sid, raw.type, raw.spec, None, {})  # type: ignore[arg-type]
            _bind_inputs(stand_in, raw.raw, raw.path, nodes, known_ids, c)
        else:  # unknown type: its input names are unknown, the stages it names are not
            _check_upstream_names(sid, raw.raw, raw.path, known_ids, c)
    if not c.problems:  # not on top of a broken input
        for sid, node in nodes.items():
            if node.spec.references is not None:
                _check_references(node, raw_inputs[sid].path[:-1] + ("with",), c)


def _check_upstream_names(sid: str, raw: Any, ipath: tuple, known_ids: list[str], c: _Collector) -> None:
    """The stages named by the ``inputs:`` of a stage of unknown type exist (its input names cannot be checked)."""
    if isinstance(raw, str):
        raw = [raw]
    if isinstance(raw, list):
        named = [(ipath + (j,), ref) for j, ref in enumerate(raw)]
    elif isinstance(raw, dict):
        named = [(ipath + (name,) + ((k,) if isinstance(refs, list) else ()), ref) for name, refs in raw.items()
                 for k, ref in enumerate(refs if isinstance(refs, list) else [refs])]
    else:
        return
    for path, ref in named:
        parsed = _parse_ref(ref, path, sid, c)
        up = parsed[0].removesuffix("[*]") if parsed else None
        if up is not None and up != sid and up not in known_ids:
            c.add(f"input refers to unknown stage {up!r}{_hint(up, known_ids)}", path, sid)


def _check_references(node: StageNode, wpath: tuple, c: _Collector) -> None:
    """Tables a stage's parameters name (a report's) must be among its inputs: 'stage.output' or a 'stage'
    bound with one output."""
    bound = [r for b in node.inputs.values() for r in (b if isinstance(b, list) else [b])]
    names = [str(r) for r in bound]
    try:
        refs = list(node.spec.references(node.params))  # type: ignore[misc]
    except Exception as exc:  # noqa: BLE001 - a third-party plugin's helper misbehaving
        c.add(f"the parameters' table references could not be listed: {type(exc).__name__}: {exc}", wpath,
              node.id)
        return
    for ref, loc in refs:
        if ref in names or [r.stage for r in bound].count(ref) == 1:
            continue
        several = [r.stage for r in bound].count(ref) > 1
        why = "several of its outputs are inputs; name one as 'stage.output'" if several else \
            f"not among the stage's inputs{_hint(ref, names)}"
        shown = ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8 else "")
        c.add(f"parameter {'.'.join(map(str, loc))!r} refers to table {ref!r}: {why}; inputs: "
              f"{shown or 'none'}", wpath + tuple(loc), node.id)


def _executor(doc: dict, c: _Collector) -> dict[str, Any]:
    """The ``executor:`` mapping (``{kind: dask, scheduler: tcp://...}``), checked for shape only."""
    raw = doc.get("executor")
    if raw is None:
        return {}
    if isinstance(raw, str):
        raw = {"kind": raw}
    if not isinstance(raw, dict) or not isinstance(raw.get("kind"), str):
        c.add(f"'executor' must be a mapping with a 'kind' (serial, process, dask), got {_type_name(raw)}",
              ("executor",))
        raise ConfigError(c.problems)
    return dict(raw)


def _bind_inputs(node: StageNode, raw: Any, ipath: tuple, nodes: dict[str, StageNode], known_ids: list[str],
                 c: _Collector) -> None:
    """Bind a stage's ``inputs:`` (a list in declaration order, or a mapping by name) into ``node.inputs``."""
    entries = _input_entries(node, raw, ipath, c)
    if entries is None:
        return
    specs = {s.name: s for s in node.spec.input_specs}
    attempted = {str(name) for name in raw} if isinstance(raw, dict) else set()
    attempted.update(name for name, _, _ in entries)  # names the user bound, even wrongly: no "missing" too
    bound: dict[str, Any] = {}
    for name, ref_raw, rpath in entries:
        spec = specs[name]
        refs_raw = ref_raw if isinstance(ref_raw, list) else [ref_raw]
        refs = []
        for k, r in enumerate(refs_raw):
            p = rpath + (k,) if isinstance(ref_raw, list) else rpath  # a missing path walks up to its parent
            ref = _resolve_ref(r, p, spec, node, nodes, known_ids, c)
            if ref is not None:
                refs.append(ref)
        if spec.many:
            bound.setdefault(name, []).extend(refs)
        elif refs:
            if len(refs) > 1:
                c.add(f"input {name!r} takes one stage, got {len(refs)}", rpath, node.id)
            bound[name] = refs[0]
    for spec in specs.values():
        if not spec.optional and not bound.get(spec.name) and spec.name not in attempted \
                and not attempted - set(specs):
            c.add(f"missing input {spec.name!r} of {node.type}" + (f" ({spec.doc})" if spec.doc else ""),
                  ipath, node.id)
    node.inputs = bound


def _input_entries(node: StageNode, raw: Any, ipath: tuple, c: _Collector) -> list[tuple[str, Any, tuple]] | None:
    """``(input name, raw reference(s), path)`` for each input the config binds; None when malformed.

    A list binds the single inputs in declaration order and the rest to the
    many input; a mapping binds by name (unknown names are problems).
    """
    specs = node.spec.input_specs
    declared = [s.name for s in specs]
    raw = [] if raw is None else [raw] if isinstance(raw, str) else raw
    entries: list[tuple[str, Any, tuple]] = []
    if isinstance(raw, list):
        many = [s for s in specs if s.many]
        if len(specs) == 1 and many:
            return [(specs[0].name, raw, ipath)]
        singles = [s for s in specs if not s.many]
        for j, ref in enumerate(raw):
            if j < len(singles):
                entries.append((singles[j].name, ref, ipath + (j,)))
            elif many:
                entries.append((many[0].name, [ref], ipath + (j,)))
            else:
                c.add(f"{node.type} takes {len(specs)} input{'s' if len(specs) != 1 else ''} "
                      f"({', '.join(declared) or 'none'}), got {len(raw)}", ipath + (j,), node.id)
                break
    elif isinstance(raw, dict):
        for name, ref in raw.items():
            if name not in declared:
                c.add(f"unknown input {name!r}{_hint(name, declared)}; {node.type} takes: "
                      f"{', '.join(declared) or 'no inputs'}", ipath + (name,), node.id, key=True)
                continue
            entries.append((name, ref, ipath + (name,)))
    else:
        c.add(f"'inputs' must be a list of stage ids or a mapping of input names to stage ids, "
              f"got {_type_name(raw)}", ipath, node.id)
        return None
    return entries


def _resolve_ref(text: Any, p: tuple, spec: Input, node: StageNode, nodes: dict[str, StageNode],
                 known_ids: list[str], c: _Collector) -> Ref | None:
    """One reference (``stage``, ``stage.output``, ``stage[*]``) of input ``spec``, or None with a problem."""
    parsed = _parse_ref(text, p, node.id, c)
    if parsed is None:
        return None
    up, output = parsed
    gather = up.endswith("[*]")
    if gather:
        up = up[:-3]
        if not spec.many:
            c.add(f"input {spec.name!r} takes one stage: only a many input can gather the variants "
                  f"of {up!r} with '[*]'", p, node.id)
            return None
    if up == node.id:
        c.add(f"stage {node.id!r} cannot take its own output as input", p, node.id)
        return None
    if up not in known_ids:
        c.add(f"input {spec.name!r} refers to unknown stage {up!r}{_hint(up, known_ids)}", p, node.id)
        return None
    if up not in nodes:
        return None  # that stage has its own problem already
    outputs = nodes[up].spec.outputs
    if output is None:
        output = outputs[0]
    elif output not in outputs:
        c.add(f"stage {up!r} ({nodes[up].type}) has no output {output!r}{_hint(output, outputs)}; "
              f"outputs: {', '.join(outputs)}", p, node.id)
        return None
    return Ref(up, output, gather)
