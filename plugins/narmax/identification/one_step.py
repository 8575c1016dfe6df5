"""Strategy ``one_step``: the stopping rule's choice on the one-step (FROLS/ERR) forward path of each output."""

from __future__ import annotations

from plugins.narmax.basis.exclusion import candidate_groups
from plugins.narmax.identification.protocol import MapFn
from plugins.narmax.selection.outputs import select_from_table
from plugins.narmax.types import CandidateTable, Chosen, IdentSpec, Selection


def one_step_selections(data: CandidateTable, spec: IdentSpec, map_fn: MapFn | None = None) -> list[Selection]:
    """Every output's one-step selection by ``spec.rules`` (one TSQR per group of outputs sharing candidates).

    Outputs whose candidates ``narmax.regressors``' ``exclude`` narrows are selected in groups
    of the same candidate set (``basis/exclusion.py``); without it, one group.
    """
    groups = candidate_groups(data.candidates, list(data.outputs), data.meta.get("exclude") or {})
    found = {s.output: s for outs, names in groups
             for s in select_from_table(data.df, names, outs, spec.rules, chunk_rows=spec.chunk_rows, map_fn=map_fn,
                                        algorithm=spec.algorithm)}
    return [found[o] for o in data.outputs]


def choose(data: CandidateTable, spec: IdentSpec, map_fn: MapFn | None = None) -> Chosen:
    """The :class:`~plugins.narmax.identification.protocol.Strategy` of this module."""
    return Chosen(one_step_selections(data, spec, map_fn))
