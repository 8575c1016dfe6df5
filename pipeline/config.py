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
"""

from __future__ import annotations

import difflib
import graphlib
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from pipeline.errors import ConfigError, PipeError, Problem
from pipeline.plugins import PluginManager
from pipeline.stage import Params, StageSpec
from pipeline.yamlpos import Marks, load_yaml

TOP_KEYS = ("name", "description", "cache", "output", "plugins", "vars", "executor", "stages")
STAGE_KEYS = ("id", "uses", "inputs", "with", "description")
ID_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
VAR_RE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")
ROOT_MARKERS = ("pyproject.toml", ".git", "pipe.toml")


@dataclass(frozen=True)
class Ref:
    """A reference to one output of an upstream stage: ``stage`` or ``stage.output``."""

    stage: str
    output: str

    def __str__(self) -> str:
        return f"{self.stage}.{self.output}"


@dataclass
class StageNode:
    id: str
    type: str
    spec: StageSpec
    params: Params
    inputs: dict[str, Ref | list[Ref]]
    line: int | None = None
    column: int | None = None
    description: str = ""

    @property
    def upstream(self) -> list[str]:
        ids: list[str] = []
        for bound in self.inputs.values():
            for ref in bound if isinstance(bound, list) else [bound]:
                if ref.stage not in ids:
                    ids.append(ref.stage)
        return ids


@dataclass
class Pipeline:
    name: str
    path: Path
    cache_dir: Path
    output_dir: Path
    stages: dict[str, StageNode]
    order: list[str]
    plugins: list[str] = field(default_factory=list)
    description: str = ""
    executor: dict[str, Any] = field(default_factory=dict)  # the config's ``executor:`` (kind + options)

    def downstream(self, stage_id: str) -> set[str]:
        """Every stage that depends on ``stage_id``, directly or not."""
        out: set[str] = set()
        frontier = [stage_id]
        while frontier:
            current = frontier.pop()
            for node in self.stages.values():
                if current in node.upstream and node.id not in out:
                    out.add(node.id)
                    frontier.append(node.id)
        return out

    def upstream_closure(self, stage_id: str) -> set[str]:
        """``stage_id`` and every stage it depends on."""
        out = {stage_id}
        frontier = [stage_id]
        while frontier:
            for up in self.stages[frontier.pop()].upstream:
                if up not in out:
                    out.add(up)
                    frontier.append(up)
        return out


def project_root(start: Path) -> Path:
    """The nearest folder at or above ``start`` holding a project marker, else ``start``."""
    for folder in (start, *start.parents):
        if any((folder / m).exists() for m in ROOT_MARKERS):
            return folder
    return start


def _hint(word: str, choices: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


class _Collector:
    def __init__(self, file: str, marks: Marks, key_marks: Marks):
        self.file, self.marks, self.key_marks = file, marks, key_marks
        self.problems: list[Problem] = []

    def add(self, message: str, path: tuple = (), stage: str | None = None, key: bool = False) -> None:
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
        self.problems.append(Problem(message, self.file, line, column, stage))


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
            loc = tuple(err["loc"])
            name = ".".join(str(p) for p in loc) or "(parameters)"
            kind = err["type"]
            if kind == "extra_forbidden":
                known = ", ".join(fields) or "none"
                msg = f"unknown parameter {name!r}{_hint(loc[-1], fields)}; {spec.name} takes: {known}"
                c.add(msg, path + loc, stage_id, key=True)
            elif kind == "missing":
                c.add(f"missing required parameter {name!r} of {spec.name}", path, stage_id)
            else:
                got = err.get("input")
                detail = err["msg"]
                got_txt = f"; got {_type_name(got)} {got!r}" if not isinstance(got, dict | list) else ""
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
    stage, _, output = text.partition(".")
    return stage, (output or None)


def load_pipeline(path: str | Path, pm: PluginManager, *, cache_dir: str | Path | None = None) -> Pipeline:
    """Read, validate and bind a pipeline file. Raises ``ConfigError`` listing every problem."""
    path = Path(path)
    file = str(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(Problem(f"cannot read the pipeline file: {exc.strerror or exc}", file)) from None
    doc, marks, key_marks = load_yaml(data, file)
    c = _Collector(file, marks, key_marks)
    if not isinstance(doc, dict):
        c.add(f"a pipeline file must be a mapping with 'name' and 'stages', got {_type_name(doc)}")
        raise ConfigError(c.problems)

    for key in doc:
        if key not in TOP_KEYS:
            c.add(f"unknown top-level key {key!r}{_hint(key, TOP_KEYS)}; allowed: {', '.join(TOP_KEYS)}",
                  (key,), key=True)
    name = doc.get("name")
    if not isinstance(name, str) or not name.strip():
        c.add("'name' is required and must be a non-empty string", ("name",) if "name" in doc else ())
        name = path.stem
    base_dir = path.resolve().parent
    root = project_root(base_dir)

    # plugins named by the config are registered before stage types are resolved
    plugin_refs = doc.get("plugins") or []
    if not isinstance(plugin_refs, list):
        c.add(f"'plugins' must be a list of module names or .py paths, got {_type_name(plugin_refs)}",
              ("plugins",))
        plugin_refs = []
    loaded: list[str] = []
    for i, ref in enumerate(plugin_refs):
        if not isinstance(ref, str):
            c.add(f"a plugin must be a module name or a .py path, got {_type_name(ref)}", ("plugins", i))
            continue
        try:
            loaded.append(pm.register_module(ref, base_dir))
        except PipeError as exc:
            c.add(str(exc), ("plugins", i))
    try:
        registry = pm.stages
    except PipeError as exc:
        c.add(str(exc), ("plugins",) if plugin_refs else ())
        raise ConfigError(c.problems) from None

    variables = doc.get("vars") or {}
    if not isinstance(variables, dict):
        c.add(f"'vars' must be a mapping of names to values, got {_type_name(variables)}", ("vars",))
        variables = {}

    raw_stages = doc.get("stages")
    if raw_stages is None:
        c.add("'stages' is required: a list of stages, each with 'id' and 'uses'")
        raw_stages = []
    elif not isinstance(raw_stages, list):
        c.add(f"'stages' must be a list, got {_type_name(raw_stages)}", ("stages",))
        raw_stages = []
    elif not raw_stages:
        c.add("'stages' is empty: a pipeline needs at least one stage", ("stages",))

    # pass 1: ids, types, params
    nodes: dict[str, StageNode] = {}
    raw_inputs: dict[str, tuple[Any, tuple]] = {}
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
                  f"got {sid!r}", spath + ("id",) if "id" in raw else spath, label)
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
            raw_inputs[sid] = (raw.get("inputs"), spath + ("inputs",))
            continue
        with_ = raw.get("with") or {}
        if not isinstance(with_, dict):
            c.add(f"'with' must be a mapping of parameters, got {_type_name(with_)}", spath + ("with",), sid)
            with_ = {}

        undefined: list[str] = []
        substituted = _substitute(with_, variables, undefined.append)
        for var in dict.fromkeys(undefined):
            c.add(f"undefined variable ${{{var}}}{_hint(var, list(variables))}; define it under 'vars'",
                  spath + ("with",), sid)
        params = None if undefined else _validate_params(spec, substituted, spath + ("with",), sid, c)
        line, column = marks.get(spath, (None, None))
        description = raw.get("description") or ""
        if params is not None:
            nodes[sid] = StageNode(sid, uses, spec, params, {}, line, column, str(description))
        raw_inputs[sid] = (raw.get("inputs"), spath + ("inputs",))

    # pass 2: bind inputs to declared input names
    known_ids = list(raw_inputs)
    for sid, node in nodes.items():
        raw, ipath = raw_inputs[sid]
        _bind_inputs(node, raw, ipath, nodes, known_ids, c)

    # pass 3: the graph must be acyclic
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

    if c.problems:
        raise ConfigError(c.problems)

    cache = Path(cache_dir) if cache_dir else None
    if cache is None:
        cache = Path(doc["cache"]) if isinstance(doc.get("cache"), str) else Path("datasets/cache")
        cache = cache if cache.is_absolute() else root / cache
    output = Path(doc["output"]) if isinstance(doc.get("output"), str) else Path("datasets/runs") / name
    output = output if output.is_absolute() else root / output
    return Pipeline(name, path, cache, output, nodes, order, loaded, str(doc.get("description") or ""),
                    _executor(doc, c))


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
    specs = node.spec.input_specs
    declared = [s.name for s in specs]
    bound: dict[str, Any] = {}
    entries: list[tuple[str, Any, tuple]] = []  # (input name, raw ref(s), path)
    attempted: set[str] = set()  # names the user bound, even wrongly: no "missing" on top of the error
    if raw is None:
        raw = []
    if isinstance(raw, str):
        raw = [raw]
    if isinstance(raw, list):
        many = [s for s in specs if s.many]
        if len(specs) == 1 and many:
            entries.append((specs[0].name, raw, ipath))
        else:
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
            attempted.add(str(name))
            if name not in declared:
                c.add(f"unknown input {name!r}{_hint(name, declared)}; {node.type} takes: "
                      f"{', '.join(declared) or 'no inputs'}", ipath + (name,), node.id, key=True)
                continue
            entries.append((name, ref, ipath + (name,)))
    else:
        c.add(f"'inputs' must be a list of stage ids or a mapping of input names to stage ids, "
              f"got {_type_name(raw)}", ipath, node.id)
        return

    attempted.update(name for name, _, _ in entries)
    for name, ref_raw, rpath in entries:
        spec = next(s for s in specs if s.name == name)
        refs_raw = ref_raw if isinstance(ref_raw, list) else [ref_raw]
        refs: list[Ref] = []
        for k, r in enumerate(refs_raw):
            p = rpath + (k,) if isinstance(ref_raw, list) else rpath  # a missing path walks up to its parent
            parsed = _parse_ref(r, p, node.id, c)
            if parsed is None:
                continue
            up, output = parsed
            if up == node.id:
                c.add(f"stage {node.id!r} cannot take its own output as input", p, node.id)
                continue
            if up not in known_ids:
                c.add(f"input {name!r} refers to unknown stage {up!r}{_hint(up, known_ids)}", p, node.id)
                continue
            if up not in nodes:
                continue  # that stage has its own problem already
            outputs = nodes[up].spec.outputs
            if output is None:
                output = outputs[0]
            elif output not in outputs:
                c.add(f"stage {up!r} ({nodes[up].type}) has no output {output!r}{_hint(output, outputs)}; "
                      f"outputs: {', '.join(outputs)}", p, node.id)
                continue
            refs.append(Ref(up, output))
        if spec.many:
            bound.setdefault(name, []).extend(refs)
        elif refs:
            if len(refs) > 1:
                c.add(f"input {name!r} takes one stage, got {len(refs)}", rpath, node.id)
            bound[name] = refs[0]
    for spec in specs:
        if not spec.optional and not bound.get(spec.name) and spec.name not in attempted \
                and not attempted - set(declared):
            c.add(f"missing input {spec.name!r} of {node.type}" + (f" ({spec.doc})" if spec.doc else ""),
                  ipath, node.id)
    node.inputs = bound
