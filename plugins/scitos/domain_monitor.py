"""The training domain of the models that drive the simulator, judged at every tick.

Every model from ``narmax.ope`` records the domain of its training regressors
(:mod:`plugins.narmax.validation.domain`). A controller that drives with such models can say, at
each tick, whether the values it feeds them lie inside what the models were fitted to. The
rules, stated once here:

- a tick is *outside* when the regressor values of any model with a recorded domain are outside
  that model's domain (``Domain.outside`` with its defaults: a variable beyond its training range
  by more than 0.1 spreads, or a nearest-neighbour distance above the training 0.99 quantile);
- its *distance* is the largest, over those models, of the nearest-neighbour distance divided by
  the model's 0.99 threshold, so 1 is the edge of the domain whatever the model's dimension;
- a tick at which no model with a domain is evaluated (no door detected) is not judged.

An episode's *outside share* is the share of its judged ticks outside; its *domain score* is the
distance of its first judged tick, known from the first scan, before the start is driven.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from plugins.narmax.terms import parse_term
from plugins.narmax.validation.domain import Domain
from plugins.narmax.validation.training_record import domain_of

QUANTILE = 0.99  # the domain's edge for the distance (Domain.outside's default too)


@dataclass(frozen=True)
class _Watched:
    """One model's domain and the (name, lag) of each of its variables."""

    output: str
    domain: Domain
    keys: tuple[tuple[str, int], ...]
    threshold: float


class DomainMonitor:
    """Judges the values fed to a set of models against their recorded training domains."""

    def __init__(self, models: Mapping[str, Any]):
        self._watched: dict[str, _Watched] = {}
        for out, model in models.items():
            dom = domain_of(model) if getattr(model, "meta", None) else None
            if dom is None:
                continue
            keys = tuple((f.name, f.lag) for f in (parse_term(v)[0] for v in dom.variables))
            threshold = dom.threshold(QUANTILE)
            self._watched[out] = _Watched(out, dom, keys, threshold if threshold > 0 else np.inf)

    @property
    def active(self) -> bool:
        """Whether any model has a recorded domain."""
        return bool(self._watched)

    def judge(self, values: Mapping[tuple[str, int], float], outputs) -> tuple[bool | None, float | None]:
        """``(outside, distance)`` of the values fed to the models of ``outputs``; ``(None, None)`` if none is watched."""
        outside, distance = None, None
        for out in outputs:
            w = self._watched.get(out)
            if w is None:
                continue
            x = np.array([[values.get(key, np.nan) for key in w.keys]], dtype=np.float64)
            flag = bool(w.domain.outside(x, quantile=QUANTILE)[0])
            dist = float(w.domain.nn_distance(x)[0] / w.threshold)
            outside = flag or bool(outside)
            distance = dist if distance is None else max(distance, dist)
        return outside, distance

    def judge_rows(
        self, values: Mapping[tuple[str, int], np.ndarray], outputs, n: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`judge` for ``n`` rows of values at once (a batch of robots).

        Returns ``(outside, distance)``, each ``(n,)`` float: ``outside`` 1.0/0.0
        and NaN for "not judged" (None in :meth:`judge`), ``distance`` NaN for
        not judged. Row ``i`` is what :meth:`judge` gives for row ``i``'s values:
        the domain's checks work row by row, and the maxima are taken in the
        same order (``max(a, b)`` keeps ``a`` unless ``b > a``).
        """
        outside, distance = np.full(n, np.nan), np.full(n, np.nan)
        judged = False
        for out in outputs:
            w = self._watched.get(out)
            if w is None:
                continue
            x = np.empty((n, len(w.keys)))
            for j, key in enumerate(w.keys):
                x[:, j] = values.get(key, np.nan)
            flag = w.domain.outside(x, quantile=QUANTILE).astype(np.float64)
            dist = w.domain.nn_distance(x) / w.threshold
            outside = flag if not judged else np.maximum(flag, outside)
            distance = dist if not judged else np.where(dist > distance, dist, distance)
            judged = True
        return outside, distance
