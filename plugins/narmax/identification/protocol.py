"""The one interface every strategy module implements: ``choose(data, spec, map_fn) -> Chosen``.

A strategy (``one_step``, ``noise_model``, ``simulation_search``, ``held_out``) reads its own
settings from ``spec.strategy`` (a frozen value of ``plugins.narmax.types``) and the shared ones
(the rules, the forward pass's algorithm, the chunk size) from ``spec``; ``map_fn`` runs the
chunks of a TSQR on the caller's executor (``ctx.map`` in a stage; None: serially).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from plugins.narmax.types import CandidateTable, Chosen, IdentSpec

MapFn = Callable[[Callable, list], list]


class Strategy(Protocol):
    """How the terms of every output are chosen (see the module docstring)."""

    def __call__(self, data: CandidateTable, spec: IdentSpec, map_fn: MapFn | None = None) -> Chosen: ...
