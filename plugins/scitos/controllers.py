"""Closed-loop controllers: the hard-wired door traversal law and identified models.

One code path drives every experiment of the paper. A :class:`ModelController`
holds models for ``v`` and/or ``omega`` (anything with ``regressors`` and
``evaluate(values)``, i.e. ``plugins.narmax.model.Model``); an output without a
model falls back to the hard-wired law of Table 2, ``v = d/40 + 1/10``,
``omega = beta/2 - alpha/4``. So:

- no models: the hard-wired controller (it relies only on the current scan);
- an ``omega`` model over ``u1..u11``: Table 1 with the hard-wired ``v``;
- ``v`` and ``omega`` models over ``d, alpha, beta``: Tables 2 and 4, with
  ``v_equilibrium`` (the paper's trick: ``v`` is raised to this value when the
  model's ``v`` falls below it near the door, so the robot passes it);
- perception models for ``d, alpha, beta`` (``blind``): after the first scan
  the features come from the models, driven by the previous features and the
  previous commands (Figure 17).

Models that carry a recorded training domain are watched (:mod:`plugins.scitos.domain_monitor`):
each :class:`Command` says whether the values fed to the models were outside it, and how far.

Features follow docs/conventions.md (see ``plugins/laser/door.py``). When the
door is not detected the robot holds its speed and drives straight
(``omega = 0``): past the last door line that is what it should do, and
before it this is what a controller that sees no door can do.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from plugins.errors import InputError
from plugins.laser.coarse import CoarseCoding
from plugins.laser.door import detect_doors
from plugins.narmax.basis.functions import CandidateFunctions
from plugins.scitos.domain_monitor import DomainMonitor
from plugins.scitos.laser import LaserSpec

FEATURES = ("d", "alpha", "beta")
COMMANDS = ("v", "omega")


class Evaluator(Protocol):
    """What the controller needs of a model (``plugins.narmax.model.Model`` has it)."""

    output: str

    @property
    def regressors(self) -> list[tuple[str, int]]: ...

    def evaluate(self, values: Mapping[tuple[str, int], Any]) -> Any: ...


def hardwired_law(d: float, alpha: float, beta: float) -> tuple[float, float]:
    """The hand-written door traversal controller (Table 2): ``(v, omega)``."""
    return d / 40.0 + 0.1, beta / 2.0 - alpha / 4.0


@dataclass
class Command:
    """A controller's output for one scan and the features it was computed from."""

    v: float
    omega: float
    features: dict[str, float]
    detected: bool
    outside: bool | None = None  # the models' inputs outside their training domain (None: not judged)
    domain_distance: float | None = None  # NN distance / the domain's 0.99 threshold (plugins/scitos/domain_monitor.py)


@dataclass
class ModelController:
    """Drive from models (or the hard-wired law where an output has no model).

    Parameters
    ----------
    laser : LaserSpec
        Beam geometry, for door detection and coarse coding.
    models : mapping output -> Evaluator
        Controller models, outputs among ``v``, ``omega``.
    perception : mapping output -> Evaluator
        Perception models for ``d``, ``alpha``, ``beta`` (used when ``blind``).
    blind : bool
        Replace perception by the perception models after the first scan.
    blind_door_passed : bool
        In blind mode, a predicted ``d <= 0`` counts as the door lost (drive on
        straight, as when a sighted robot's laser loses the door).
    blind_door_latched : bool
        With ``blind_door_passed``: once a predicted ``d <= 0``, the door stays
        passed until :meth:`reset` (predictions past the singularity are not
        steered on, even when they return to ``d > 0``).
    v_equilibrium : float or None
        Lower bound on ``v`` (the paper's equilibrium option).
    coding : CoarseCoding
        How a scan becomes ``u1..u<sectors>`` (the ``laser.coarse_code`` rule the
        model was trained with; default the paper's 11 sector means).
    """

    laser: LaserSpec
    models: Mapping[str, Evaluator] = field(default_factory=dict)
    perception: Mapping[str, Evaluator] = field(default_factory=dict)
    blind: bool = False
    v_equilibrium: float | None = None
    coding: CoarseCoding = field(default_factory=CoarseCoding)
    blind_door_passed: bool = False
    blind_door_latched: bool = False
    _passed: bool = field(default=False, init=False, repr=False)
    _history: dict[str, list[float]] = field(default_factory=dict, init=False, repr=False)
    _current: set[str] = field(default_factory=set, init=False, repr=False)
    _needs_u: bool = field(default=False, init=False, repr=False)
    _max_lag: int = field(default=0, init=False, repr=False)
    _functions: CandidateFunctions = field(default_factory=lambda: CandidateFunctions({}), init=False, repr=False)
    _monitor: DomainMonitor = field(default_factory=lambda: DomainMonitor({}), init=False, repr=False)

    def __post_init__(self) -> None:
        bad = set(self.models) - set(COMMANDS)
        if bad:
            raise InputError(
                f"controller models must have outputs v and/or omega, got {sorted(bad)}"
            )
        bad = set(self.perception) - set(FEATURES)
        if bad:
            raise InputError(
                f"perception models must have outputs d, alpha, beta, got {sorted(bad)}"
            )
        if self.blind and set(self.perception) != set(FEATURES):
            raise InputError(
                "blind mode needs perception models for d, alpha and beta; got "
                f"{sorted(self.perception) or 'none'}"
            )
        sector_names = {f"u{i + 1}" for i in range(self.coding.sectors)}
        known = set(FEATURES) | set(COMMANDS) | sector_names
        # candidate functions (plugins/narmax/basis/functions.py) are recomputed from the simulated values
        self._functions = CandidateFunctions.from_models([*self.models.values(), *self.perception.values()])
        for f in self._functions.names:
            unknown = sorted(self._functions.reads(f) - known)
            if unknown:
                raise InputError(f"candidate function {f!r} reads {unknown}, which the simulator does not provide")
        known |= set(self._functions.names)
        for kind, group in (("controller", self.models), ("perception", self.perception)):
            for out, m in group.items():
                unknown = sorted({name for name, _ in m.regressors} - known)
                if unknown:
                    raise InputError(
                        f"{kind} model {out!r} reads {unknown}, which the simulator does not "
                        f"provide (it provides d, alpha, beta, v, omega, u1..u{self.coding.sectors})"
                    )
                for name, lag in m.regressors:
                    current = {name} if name not in self._functions.exprs else self._functions.reads(name)
                    if group is self.perception and lag == 0 and current & set(FEATURES + COMMANDS):
                        raise InputError(
                            f"perception model {out!r} reads {name}(k); it may only use past values"
                        )
                    self._max_lag = max(self._max_lag, lag)
        self._needs_u = any(
            name in sector_names for m in self.models.values() for name, _ in m.regressors
        ) or bool(set(self._functions.arguments) & sector_names)
        self._monitor = DomainMonitor({**self.models, **(self.perception if self.blind else {})})
        self.reset()

    def reset(self) -> None:
        """Forget the history: call at the start of every episode."""
        self._history = {}
        self._current = set()
        self._passed = False

    def _values(self) -> dict[tuple[str, int], float]:
        # lag j of a variable is its value j scans ago. Names in ``_current`` already hold the
        # value of this scan (features once perceived), the others (commands) do not yet.
        # Before enough history exists the oldest value stands in; the robot starts at rest.
        vals: dict[tuple[str, int], float] = {}
        for name in COMMANDS:
            for lag in range(1, self._max_lag + 1):
                vals[(name, lag)] = 0.0
        for name, hist in self._history.items():
            cur = name in self._current
            for lag in range(0 if cur else 1, self._max_lag + 1):
                idx = len(hist) - 1 - lag if cur else len(hist) - lag
                vals[(name, lag)] = hist[max(idx, 0)]
        return vals

    def _push(self, name: str, value: float, current: bool = True) -> None:
        self._history.setdefault(name, []).append(float(value))
        if current:
            self._current.add(name)

    def command(self, ranges: np.ndarray, k: int) -> Command:
        """The command for scan ``k`` of the episode (``ranges`` shape (n_beams,))."""
        self._current = set()
        seen: tuple[bool | None, float | None] = (None, None)  # perception models' domain check
        if self.blind and k > 0:
            past = self._values()  # nothing of scan k yet: only lags >= 1
            for m in self.perception.values():
                self._functions.fill(past, m.regressors)
            feats = {f: float(self.perception[f].evaluate(past)) for f in FEATURES}
            seen = self._monitor.judge(past, FEATURES)
            # A predicted d <= 0 puts the robot at or past the door centre, where (d, alpha, beta)
            # are singular: with blind_door_passed it counts as the door lost, as a sighted robot's.
            passed = self.blind_door_passed and (self._passed or not feats["d"] > 0)
            self._passed = passed and self.blind_door_latched
            detected = not passed
        else:
            det = detect_doors(
                ranges,
                self.laser.angle_min,
                self.laser.angle_increment,
                self.laser.range_max,
                range_min=self.laser.range_min,
            )
            detected = bool(det["detected"])
            feats = {f: float(det[f]) for f in FEATURES}
        for f in FEATURES:
            self._push(f, feats[f])
        if self._needs_u:
            las = self.laser
            u = self.coding.apply(ranges, las.angle_min, las.angle_increment, las.range_max)
            for i, val in enumerate(u):
                self._push(f"u{i + 1}", val)

        if not detected or not all(np.isfinite(list(feats.values()))):
            hist = self._history.get("v")
            v, omega = (hist[-1] if hist else 0.0), 0.0
            return Command(v, omega, feats, False, *seen)
        vals = self._values()
        for m in self.models.values():
            self._functions.fill(vals, m.regressors)
        outside, distance = _worst(seen, self._monitor.judge(vals, self.models))
        v_hw, w_hw = hardwired_law(feats["d"], feats["alpha"], feats["beta"])
        v = float(self.models["v"].evaluate(vals)) if "v" in self.models else v_hw
        omega = float(self.models["omega"].evaluate(vals)) if "omega" in self.models else w_hw
        if self.v_equilibrium is not None and v < self.v_equilibrium:
            v = self.v_equilibrium
        return Command(v, omega, feats, True, outside, distance)

    @property
    def functions(self) -> CandidateFunctions:
        """The candidate functions the models read, recomputed from the simulated values."""
        return self._functions

    @property
    def monitor(self) -> DomainMonitor:
        """The domain check of the driving models."""
        return self._monitor

    @property
    def max_lag(self) -> int:
        """The largest lag any model reads."""
        return self._max_lag

    @property
    def needs_u(self) -> bool:
        """Whether a model reads the coarse-coded scan ``u1..uN``."""
        return self._needs_u

    @property
    def watches_domain(self) -> bool:
        """Whether any driving model carries a recorded training domain."""
        return self._monitor.active

    def commit(self, v: float, omega: float) -> None:
        """Record the command actually applied (after limits): the models' ``v``, ``omega`` history."""
        self._push("v", v, current=False)
        self._push("omega", omega, current=False)


def _worst(a: tuple[bool | None, float | None], b: tuple[bool | None, float | None]):
    """Two domain judgements combined: outside if either is, the larger distance (None: not judged)."""
    outside = None if a[0] is None and b[0] is None else bool(a[0]) or bool(b[0])
    dists = [d for d in (a[1], b[1]) if d is not None]
    return outside, (max(dists) if dists else None)
