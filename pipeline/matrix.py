"""Parameter sweeps: ``matrix:`` on a stage expands it into one stage per combination.

::

    - id: model
      uses: narmax.ope
      inputs: [terms]
      matrix: {degree: [1, 2, 3], criterion: [aic, bic]}

gives six stages ``model[degree=1,criterion=aic]`` ... ``model[degree=3,criterion=bic]``.
Stages downstream expand with it: a stage whose (single) input is ``model``
becomes one stage per variant, bound to the matching variant; a stage reached
through two paths from the same sweep is matched on it, not crossed (DVC and
Snakemake wildcards behave the same way); so does a stage that takes it in a
``many`` input (``narmax.validate``'s models: one validation per variant). An
input declared ``gather`` (``narmax.compare``), or a many input bound to
``model[*]`` in the config, is not expanded: it receives every variant (its
tables carry ``Table.variant``), which is how sweeps are compared.

Expansion happens on the validated graph, so every combination's parameters
are checked before anything runs, and a variant is an ordinary stage: its
cache key depends on its own parameters only.

Variant ids are injective (:func:`value_texts`): a value whose readable text loses
nothing (``2``, ``aic``, ``0.5``) appears as it is; one whose text is lossy (a mapping,
a list, ``./a.csv`` with its ``/``) always carries ``-`` and 8 hex digits of a hash of
the value, and so does a plain value whose text another value of the same key shares
(``1`` and ``"1"``, ``true`` and ``"true"``). Two values that validate to the same
parameters are one variant listed twice: the config loader refuses them, as it refuses
an id that still collides.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import re
from collections.abc import Callable, Mapping
from typing import Any

from pipeline.graph import Ref, StageNode

#: source stage id -> the parameter values of its variant, in matrix order
Assignment = dict[str, tuple[tuple[str, Any], ...]]
#: swept stage id -> matrix key -> canonical form of a value -> its text in variant ids
Texts = dict[str, dict[str, dict[str, str]]]
_UNSAFE = re.compile(r"[^A-Za-z0-9_.+\-]")
HASH_DIGITS = 8  # of sha256: 1,000 lossy values of one key collide with odds of about 1 in 10,000


def combinations(matrix: Mapping[str, list]) -> list[dict[str, Any]]:
    """Every combination of a matrix, the first key varying slowest: ``{degree: [1, 2], c: [a]}`` -> 2."""
    keys = list(matrix)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*(matrix[k] for k in keys))]


def set_dotted(mapping: dict, dotted: str, value: Any) -> dict:
    """A copy of ``mapping`` with ``a.b.c`` set to ``value`` (nested parameter models), parents created."""
    out = deep_copy(mapping)
    node = out
    keys = dotted.split(".")
    for key in keys[:-1]:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[keys[-1]] = value
    return out


def deep_copy(value: Any) -> Any:
    """A copy of plain YAML-shaped data (dicts, lists, scalars)."""
    if isinstance(value, dict):
        return {k: deep_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [deep_copy(v) for v in value]
    return value


def format_value(value: Any) -> str:
    """A value as it appears in a variant id: YAML-like scalars, compact JSON otherwise, path-safe."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif value is None:
        text = "null"
    elif isinstance(value, str | int | float):
        text = str(value)
    else:
        text = json.dumps(value, separators=(",", ":"), default=str)
    return _UNSAFE.sub("_", text) or "_"


def canonical(value: Any) -> str:
    """A YAML value as text that tells every two values apart: ``1``, ``1.0``, ``"1"`` and ``true`` differ."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"),
                      default=lambda v: {"__type__": type(v).__name__, "value": str(v)})


def is_simple(value: Any) -> bool:
    """A scalar whose text in an id loses nothing: a number, a boolean, null or a string of safe characters."""
    if isinstance(value, str):
        return bool(value) and format_value(value) == value
    return value is None or isinstance(value, bool | int | float)


def value_texts(values: list[Any]) -> dict[str, str]:
    """The text of each value of one matrix key in variant ids, by :func:`canonical` form.

    A simple value appears as it is, unless another value of the key has the same text; every
    other value carries ``-`` and a short hash of its canonical form (also when it collides with
    nothing, so that an id does not change when a value is added to the matrix).
    """
    distinct = {canonical(v): v for v in values}
    readable = {c: format_value(v) for c, v in distinct.items()}
    counts: dict[str, int] = {}
    for text in readable.values():
        counts[text] = counts.get(text, 0) + 1
    return {c: text if is_simple(distinct[c]) and counts[text] == 1
            else f"{text}-{hashlib.sha256(c.encode()).hexdigest()[:HASH_DIGITS]}"
            for c, text in readable.items()}


def sweep_texts(sweeps: Mapping[str, list[tuple[dict, Any]]]) -> Texts:
    """:func:`value_texts` of every key of every swept stage."""
    out: Texts = {}
    for sid, combos in sweeps.items():
        keys = dict.fromkeys(k for combo, _ in combos for k in combo)
        out[sid] = {k: value_texts([combo[k] for combo, _ in combos if k in combo]) for k in keys}
    return out


def variant_id(base: str, assignment: Assignment, texts: Texts | None = None) -> str:
    """``base[name=value,...]``; a parameter swept by two stages is qualified with its stage.

    ``texts`` (:func:`sweep_texts`) gives each value's text; without it a value is shown by
    :func:`format_value` alone, which two values can share.
    """
    if not assignment:
        return base
    names = [name for pairs in assignment.values() for name, _ in pairs]
    parts = []
    for source, pairs in assignment.items():
        for name, value in pairs:
            label = name if names.count(name) == 1 else f"{source}.{name}"
            known = (texts or {}).get(source, {}).get(name, {})
            parts.append(f"{label}={known.get(canonical(value)) or format_value(value)}")
    return f"{base}[{','.join(parts)}]"


def split_ref(text: str) -> tuple[str, str]:
    """``stage``, ``stage.output``, ``model[degree=0.5].out`` -> (stage id, output or '')."""
    if "[" in text and "]" in text:
        end = text.rindex("]") + 1
        rest = text[end:]
        return text[:end], rest[1:] if rest.startswith(".") else rest
    stage, _, output = text.partition(".")
    return stage, output


def _merge(a: Assignment, b: Assignment) -> Assignment | None:
    """The union of two assignments, or None when they disagree on a shared sweep."""
    for source in a.keys() & b.keys():
        if a[source] != b[source]:
            return None
    return {**a, **b}


def _key(a: Assignment) -> str:
    return json.dumps(sorted(a.items()), default=str)


def _consistent(variant: Assignment, assignment: Assignment) -> bool:
    return all(assignment[s] == v for s, v in variant.items() if s in assignment)


def expand(nodes: dict[str, StageNode], order: list[str], sweeps: Mapping[str, list[tuple[dict, Any]]],
           on_collision: Callable[[str, str], None] | None = None,
           ) -> tuple[dict[str, StageNode], list[str], dict[str, list[str]]]:
    """Expand swept stages and everything downstream of them.

    Parameters
    ----------
    nodes, order:
        The validated graph and a topological order of it.
    sweeps:
        stage id -> ``[(combination, validated params), ...]`` for stages with a ``matrix``.
    on_collision:
        Called with (base stage id, variant id) when two variants would share an id (the
        second is then not made); by default a ``ValueError``.

    Returns
    -------
    The expanded nodes and order, and base id -> variant ids for every stage that expanded.
    """
    if not sweeps:
        return nodes, order, {}
    texts = sweep_texts(sweeps)
    out: dict[str, StageNode] = {}
    new_order: list[str] = []
    variants: dict[str, list[str]] = {}
    assigned: dict[str, list[tuple[str, Assignment]]] = {}  # base id -> [(variant id, assignment)]
    for sid in order:
        node = nodes[sid]
        gathers = {i.name for i in node.spec.input_specs if i.gather}
        options: list[Assignment] = [{}]
        for name, bound in node.inputs.items():
            for ref in bound if isinstance(bound, list) else [bound]:
                if name in gathers or ref.gather:
                    continue
                merged = {}
                for a in options:
                    for _, v in assigned[ref.stage]:
                        m = _merge(a, v)
                        if m is not None:
                            merged.setdefault(_key(m), m)
                options = list(merged.values())
        own = sweeps.get(sid) or [({}, node.params)]
        made: list[tuple[str, Assignment]] = []
        for a in options:
            for combo, params in own:
                assignment = {**a, sid: tuple(combo.items())} if combo else a
                vid = variant_id(sid, assignment, texts)
                if vid in out:
                    if on_collision is None:
                        raise ValueError(f"two variants of {sid!r} share the id {vid!r}")
                    on_collision(sid, vid)
                    continue
                inputs = {name: _rebind(bound, assignment, assigned, name in gathers)
                          for name, bound in node.inputs.items()}
                flat = {name: value for pairs in assignment.values() for name, value in pairs}
                out[vid] = dataclasses.replace(node, id=vid, params=params, inputs=inputs, variant=flat, base=sid)
                new_order.append(vid)
                made.append((vid, assignment))
        assigned[sid] = made
        if len(made) > 1 or made[0][0] != sid:
            variants[sid] = [vid for vid, _ in made]
    return out, new_order, variants


def _rebind(bound: Ref | list[Ref], assignment: Assignment, assigned: dict[str, list[tuple[str, Assignment]]],
            gather: bool):
    """Point each reference at the variants the node's assignment selects: one, or all it agrees with."""
    refs = bound if isinstance(bound, list) else [bound]
    out = []
    for r in refs:
        chosen = [vid for vid, v in assigned[r.stage] if _consistent(v, assignment)]
        if not (gather or r.gather):
            (only,) = chosen  # the assignment includes every swept value of this upstream: exactly one
            chosen = [only]
        out += [dataclasses.replace(r, stage=vid, gather=False) for vid in chosen]
    return out if isinstance(bound, list) else out[0]
