"""Strategy ``structure``: iterative OFR restarted from each selected term, sizes by the extended BIC (issue 33).

The structure mode of docs/identification.md: ``selection/iterative_ofr.py`` re-runs the forward
pass from each term it selected and keeps the structure with the lowest criterion, aimed at
ERR-misleading structures. Without a noise model, one iOFR selection per output (outputs sharing
candidates: one R factor); with one, the iOFR selection runs inside extended least squares and
the NARMAX models are guarded as the noise model's (``noise_model``).
"""

from __future__ import annotations

from functools import partial

from plugins.narmax.basis.exclusion import candidate_groups
from plugins.narmax.identification.noise_model import guard_noise_models, noise_selections
from plugins.narmax.identification.protocol import MapFn
from plugins.narmax.selection.iterative_ofr import iofr_select, structure_selection
from plugins.narmax.terms import is_noise, parse_term
from plugins.narmax.types import CandidateTable, Chosen, IdentSpec, Structure

EXTRA = {"selection": "structure"}


def choose(data: CandidateTable, spec: IdentSpec, map_fn: MapFn | None = None) -> Chosen:
    """The :class:`~plugins.narmax.identification.protocol.Strategy` of this module."""
    how: Structure = spec.strategy
    if how.noise is None:
        groups = candidate_groups(data.candidates, list(data.outputs), data.meta.get("exclude") or {})
        found = {s.output: s for outs, names in groups
                 for s in structure_selection(data.df, names, outs, max_terms=spec.rules.max_terms,
                                              chunk_rows=spec.chunk_rows, score=how.score)}
        return Chosen([found[o] for o in data.outputs], extra=EXTRA)
    found = noise_selections(data, spec, how.noise, selector=partial(iofr_select, score=how.score))
    selections = guard_noise_models(data, [s for s, _ in found], spec)
    fits = {s.output: f for s, f in found}  # noise meta only where the noise model was kept
    fits = {s.output: fits[s.output] for s in selections if any(is_noise(parse_term(t)) for t in s.terms)}
    return Chosen(selections, fits, extra=EXTRA, noise=how.noise)
