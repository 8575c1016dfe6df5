"""The controller of :mod:`plugins.scitos.controllers` for a batch of robots: one evaluation per tick.

:class:`BatchController` drives ``n`` episodes that advance together (the batched
simulator, :mod:`plugins.scitos.episode_batch`). It takes its models, rules and
checks from a :class:`~plugins.scitos.controllers.ModelController` (so a bad model
fails the same way) and does per tick, for all robots still running, what that
controller does for one: one :func:`~plugins.laser.door.detect_doors` call on the
stacked scans, one call of each model on arrays of regressor values, one k-d tree
query of each domain. The arithmetic is element-wise and in the same order, so
each robot's commands are bit for bit those of its own
:class:`~plugins.scitos.controllers.ModelController` (the tests compare whole
episodes). ``ModelController`` stays the reference.

Histories hold one ``(n,)`` array per tick for every episode of the batch: all
robots still running are at the same tick, so lag ``j`` is the same entry for all
of them; a robot that ended keeps its entries, which nobody reads again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plugins.laser.door import detect_doors
from plugins.scitos.controllers import COMMANDS, FEATURES, ModelController, hardwired_law


@dataclass
class BatchCommand:
    """The controllers' outputs for one tick of ``m`` robots; rows follow the ``rows`` asked for."""

    v: np.ndarray  # (m,)
    omega: np.ndarray  # (m,)
    features: np.ndarray  # (m, 3) d, alpha, beta the command was computed from
    detected: np.ndarray  # (m,) bool
    outside: np.ndarray  # (m,) 1.0 / 0.0, NaN: not judged
    distance: np.ndarray  # (m,) NaN: not judged


def _rows(value, m: int) -> np.ndarray:
    """A model's value as ``(m,)`` float64 (a constant model gives a scalar)."""
    return np.broadcast_to(np.asarray(value, dtype=np.float64), (m,))


def _worst(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]):
    """``controllers._worst`` row by row, NaN standing for None."""
    out_a, out_b = a[0], b[0]
    outside = np.where(np.isnan(out_a) & np.isnan(out_b), np.nan, ((out_a == 1) | (out_b == 1)).astype(np.float64))
    da, db = a[1], b[1]
    distance = np.where(np.isnan(da), db, np.where(np.isnan(db), da, np.where(db > da, db, da)))
    return outside, distance


class BatchController:
    """``n`` copies of one :class:`ModelController`, evaluated together.

    Parameters
    ----------
    controller : ModelController
        The controller every robot runs (models, rules, coding, domain).
    n : int
        Robots in the batch.
    """

    def __init__(self, controller: ModelController, n: int):
        self.c = controller
        self.n = n
        self._history: dict[str, list[np.ndarray]] = {}
        self._current: set[str] = set()
        self._passed = np.zeros(n, dtype=bool)

    def _push(self, name: str, rows: np.ndarray, value: np.ndarray, current: bool = True) -> None:
        full = np.full(self.n, np.nan)
        full[rows] = value
        self._history.setdefault(name, []).append(full)
        if current:
            self._current.add(name)

    def _values(self, rows: np.ndarray) -> dict[tuple[str, int], np.ndarray]:
        """``ModelController._values`` for the robots ``rows``: lag j is the entry j ticks back."""
        max_lag = self.c.max_lag
        vals: dict[tuple[str, int], np.ndarray] = {}
        for name in COMMANDS:
            for lag in range(1, max_lag + 1):
                vals[(name, lag)] = np.zeros(rows.size)
        for name, hist in self._history.items():
            cur = name in self._current
            for lag in range(0 if cur else 1, max_lag + 1):
                idx = len(hist) - 1 - lag if cur else len(hist) - lag
                vals[(name, lag)] = hist[max(idx, 0)][rows]
        return vals

    def _fill(self, values: dict, needed) -> None:
        """``CandidateFunctions.fill`` on arrays: each function regressor from its arguments at its lag."""
        functions = self.c.functions
        for name, lag in needed:
            if name in functions.exprs and (name, lag) not in values:
                env = {a: values[(a, lag)] for a in functions.reads(name)}
                values[(name, lag)] = functions.columns(env, [name])[name]

    def _blind_features(self, rows: np.ndarray):
        """Features predicted by the perception models, the door-passed rule, their domain check."""
        c, m = self.c, rows.size
        past = self._values(rows)
        for model in c.perception.values():
            self._fill(past, model.regressors)
        feats = {f: _rows(c.perception[f].evaluate(past), m) for f in FEATURES}
        seen = c.monitor.judge_rows(past, FEATURES, m)
        if c.blind_door_passed:
            passed = self._passed[rows] | ~(feats["d"] > 0)
            self._passed[rows] = passed & c.blind_door_latched
        else:
            passed = np.zeros(m, dtype=bool)
        return feats, ~passed, seen

    def _sighted_features(self, ranges: np.ndarray):
        las = self.c.laser
        det = detect_doors(ranges, las.angle_min, las.angle_increment, las.range_max, range_min=las.range_min)
        return {f: np.asarray(det[f], dtype=np.float64) for f in FEATURES}, np.asarray(det["detected"], dtype=bool)

    def command(self, ranges: np.ndarray, k: int, rows: np.ndarray) -> BatchCommand:
        """The commands for scan ``k`` of the robots ``rows`` (``ranges`` shape (m, n_beams))."""
        c, m = self.c, rows.size
        self._current = set()
        seen = (np.full(m, np.nan), np.full(m, np.nan))
        if c.blind and k > 0:
            feats, detected, seen = self._blind_features(rows)
        else:
            feats, detected = self._sighted_features(ranges)
        for f in FEATURES:
            self._push(f, rows, feats[f])
        if c.needs_u:
            las = c.laser
            u = np.atleast_2d(c.coding.apply(ranges, las.angle_min, las.angle_increment, las.range_max))
            for i in range(u.shape[1]):
                self._push(f"u{i + 1}", rows, u[:, i])
        matrix = np.stack([feats[f] for f in FEATURES], axis=1)
        ok = detected & np.isfinite(matrix).all(axis=1)
        hist = self._history.get("v")
        v = hist[-1][rows].copy() if hist else np.zeros(m)
        omega = np.zeros(m)
        outside, distance = seen[0].copy(), seen[1].copy()
        if ok.any():
            sel = np.flatnonzero(ok)
            vals = {key: val[sel] for key, val in self._values(rows).items()}
            for model in c.models.values():
                self._fill(vals, model.regressors)
            judged = c.monitor.judge_rows(vals, c.models, sel.size)
            outside[sel], distance[sel] = _worst((seen[0][sel], seen[1][sel]), judged)
            v_hw, w_hw = hardwired_law(matrix[sel, 0], matrix[sel, 1], matrix[sel, 2])
            v_ok = _rows(c.models["v"].evaluate(vals), sel.size) if "v" in c.models else v_hw
            w_ok = _rows(c.models["omega"].evaluate(vals), sel.size) if "omega" in c.models else w_hw
            if c.v_equilibrium is not None:
                v_ok = np.where(v_ok < c.v_equilibrium, c.v_equilibrium, v_ok)
            v[sel], omega[sel] = v_ok, w_ok
        return BatchCommand(v, omega, matrix, ok, outside, distance)

    def commit(self, rows: np.ndarray, v: np.ndarray, omega: np.ndarray) -> None:
        """Record the commands applied (after limits) to the robots ``rows``."""
        self._push("v", rows, v, current=False)
        self._push("omega", rows, omega, current=False)
