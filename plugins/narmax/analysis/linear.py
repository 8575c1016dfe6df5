"""The linearised response of a polynomial model set around an equilibrium.

A set of models ``y_i(k) = f_i(y(k), y(k-1), ..., u(k), u(k-1), ...)`` (one per output; a model
may read other outputs at lag 0, not its own) is linearised at an operating point: the inputs
``u*`` are given, the outputs ``y*`` solve ``y* = f(y*, ..., y*, u*, ..., u*)`` (Newton's method
from a start, :func:`scipy.optimize.root`). The derivatives of each monomial are exact
(``d/dx c x^p z = c p x^(p-1) z``), so for a linear ARX model the linearisation is the model.

Around the point the deviations obey ``(I - A_0) dy(k) = sum_l A_l dy(k-l) + sum_l B_l du(k-l)``.
Then

- the **poles** are the eigenvalues of the block companion matrix of
  ``(I - A_0)^-1 A_1 .. A_n`` (the roots of ``det(I - A_0 - sum_l A_l z^-l) = 0``); the set is
  locally **stable** when every pole lies inside the unit circle;
- each pole ``z`` maps to ``s = ln(z) / dt`` (``dt`` the sample time): **time constant**
  ``-1 / Re(s)``, **natural frequency** ``|s|``, **damping ratio** ``-Re(s) / |s|``; a real pole in
  (0, 1) is a first-order lag, ``tau = -dt / ln(z)`` (Franklin, Powell and Workman, Digital
  Control of Dynamic Systems, ch. 4); a negative real pole has no continuous counterpart (it
  alternates in sign every step) and is reported with damping from the principal logarithm;
- the **static gain** from input ``r`` to output ``i`` is ``G = (I - A_0 - sum_l A_l)^-1
  sum_l B_l``, the change of the equilibrium output per unit change of the input.

Each pole is attributed to the output with the largest participation factor in it (the product
of the pole's left and right eigenvector entries, summed over the output's lags; Perez-Arriaga,
Verghese and Schweppe 1982), so a decoupled MIMO model's poles read as "the pole of ``v``" and
"the pole of ``omega``", and in a cascade a pole stays with the output whose equation makes it.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from plugins.errors import InputError
from plugins.narmax.model import Model
from plugins.narmax.terms import parse_term
from plugins.narmax.validation.training_record import domain_of


@dataclass(frozen=True)
class Linearised:
    """The linear model at an operating point: ``A[l]`` (m, m) for lags 0..n, ``B[l]`` (m, r) for lags 0..nb."""

    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    y0: np.ndarray  # (m,) equilibrium outputs
    u0: np.ndarray  # (r,) the inputs there
    A: np.ndarray  # (n + 1, m, m)
    B: np.ndarray  # (nb + 1, m, r)


@dataclass(frozen=True)
class Pole:
    """One pole of the linearised model, in discrete and continuous time."""

    z: complex
    output: str  # the output with the largest participation factor in this pole
    time_constant: float | None  # seconds (steps without a sample time); None for |z| >= 1 or z == 0
    natural_frequency: float | None  # rad/s (rad/step without a sample time)
    damping: float | None  # the damping ratio; None for z == 0

    @property
    def stable(self) -> bool:
        return abs(self.z) < 1.0


def variables(models: Mapping[str, Model]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The outputs (the models' keys) and the inputs (every other variable the models read), in order."""
    outputs = tuple(models)
    inputs = tuple(dict.fromkeys(n for m in models.values() for n, _ in m.regressors if n not in models))
    for out, m in models.items():
        if (out, 0) in m.regressors:
            raise InputError(f"model {out!r} reads {out}(k): an output cannot be its own regressor at lag 0")
    return outputs, inputs


def _derivative(model: Model, values: Mapping[tuple[str, int], float], wrt: tuple[str, int]) -> float:
    """d model / d wrt at ``values``, term by term (exact for polynomials)."""
    total = 0.0
    for term, c in zip(model.factors, model.coefficients, strict=True):
        powers = {(f.name, f.lag): f.power for f in term}
        p = powers.get(wrt, 0)
        if p == 0:
            continue
        rest = math.prod(values[key] ** q for key, q in powers.items() if key != wrt)
        total += float(c) * p * values[wrt] ** (p - 1) * rest
    return total


def _at(models: Mapping[str, Model], y: np.ndarray, u: np.ndarray, inputs: Sequence[str]) -> dict[tuple[str, int], float]:
    """Every regressor of the set at the constant point (y, u)."""
    level = {**dict(zip(models, y.tolist(), strict=True)), **dict(zip(inputs, u.tolist(), strict=True))}
    return {key: level[key[0]] for m in models.values() for key in m.regressors}


def equilibrium(models: Mapping[str, Model], u0: Mapping[str, float], start: Mapping[str, float] | None = None) -> np.ndarray:
    """The outputs ``y*`` with ``y* = f(y*, u*)`` for the inputs ``u0`` (InputError when none is found)."""
    from scipy.optimize import root  # imported when analysing: light start-up

    outputs, inputs = variables(models)
    u = np.array([float(u0.get(n, 0.0)) for n in inputs])
    guess = np.array([float((start or {}).get(o, 0.0)) for o in outputs])
    procs = [m.process() for m in models.values()]

    def residual(y: np.ndarray) -> np.ndarray:
        values = _at(models, y, u, inputs)
        return y - np.array([float(m.evaluate({k: values[k] for k in m.regressors})) for m in procs])

    sol = root(residual, guess, method="hybr")
    found = bool(sol.success) and bool(np.all(np.isfinite(sol.x)))
    if not found or np.max(np.abs(residual(sol.x))) > 1e-8 * (1 + np.max(np.abs(sol.x))):
        given = dict(zip(inputs, u.tolist(), strict=True))
        raise InputError(f"no equilibrium of the outputs {list(outputs)} found for the inputs {given} from "
                         f"{dict(zip(outputs, guess.tolist(), strict=True))} ({sol.message.strip()}); give the outputs' "
                         "levels in operating_point as a start, or choose inputs inside the training range")
    return sol.x


def linearise(models: Mapping[str, Model], u0: Mapping[str, float], start: Mapping[str, float] | None = None) -> Linearised:
    """The Jacobians of the model set at its equilibrium for the inputs ``u0``."""
    models = {o: m.process() for o, m in models.items()}
    outputs, inputs = variables(models)
    y0 = equilibrium(models, u0, start)
    u = np.array([float(u0.get(n, 0.0)) for n in inputs])
    values = _at(models, y0, u, inputs)
    n = max([lag for m in models.values() for name, lag in m.regressors if name in models], default=0)
    nb = max([lag for m in models.values() for name, lag in m.regressors if name not in models], default=0)
    A, B = np.zeros((n + 1, len(outputs), len(outputs))), np.zeros((nb + 1, len(outputs), len(inputs)))
    for i, m in enumerate(models.values()):
        for name, lag in m.regressors:
            d = _derivative(m, values, (name, lag))
            if name in models:
                A[lag, i, outputs.index(name)] = d
            else:
                B[lag, i, inputs.index(name)] = d
    return Linearised(outputs, inputs, y0, u, A, B)


def companion(lin: Linearised) -> np.ndarray:
    """The block companion matrix of the autoregressive part, ``(m n, m n)`` (empty for a static set)."""
    m, n = len(lin.outputs), lin.A.shape[0] - 1
    if n == 0:
        return np.zeros((0, 0))
    M0 = np.linalg.inv(np.eye(m) - lin.A[0])
    C = np.zeros((m * n, m * n))
    C[:m, :] = np.hstack([M0 @ lin.A[lag] for lag in range(1, n + 1)])
    C[m:, :-m] = np.eye(m * (n - 1))
    return C


def static_gains(lin: Linearised) -> np.ndarray:
    """``(m, r)``: the equilibrium outputs' change per unit change of each input (inf/nan at a pole at 1)."""
    m = len(lin.outputs)
    with np.errstate(all="ignore"):
        try:
            return np.linalg.solve(np.eye(m) - lin.A.sum(axis=0), lin.B.sum(axis=0))
        except np.linalg.LinAlgError:
            return np.full((m, len(lin.inputs)), np.nan)


def poles(lin: Linearised, sample_time: float | None) -> list[Pole]:
    """The poles (by decreasing magnitude), in seconds with a ``sample_time``, else in steps."""
    C = companion(lin)
    if C.size == 0:
        return []
    z, right = np.linalg.eig(C)
    left = np.linalg.pinv(right)  # rows: the left eigenvectors, scaled so that left @ right = I
    m, dt = len(lin.outputs), sample_time or 1.0
    out = []
    for j in np.argsort(-np.abs(z), kind="stable"):
        share = np.abs(left[j, :] * right[:, j]).reshape(-1, m).sum(axis=0)  # participation per output, over lags
        out.append(_pole(complex(z[j]), lin.outputs[int(np.argmax(share))], dt))
    return out


def _pole(z: complex, output: str, dt: float) -> Pole:
    if abs(z) < 1e-300:
        return Pole(z, output, None, None, None)
    s = cmath.log(z) / dt
    tau = -1.0 / s.real if s.real < 0 else None
    return Pole(z, output, tau, abs(s), -s.real / abs(s) if abs(s) > 0 else None)


def training_levels(models: Mapping[str, Model]) -> dict[str, tuple[float, float]]:
    """Per variable the models' recorded training domain covers: (mean, range) over the training rows.

    Read from each model's ``domain`` metadata (:mod:`plugins.narmax.validation.domain`); the
    first lag recorded of a variable stands for it. Variables without a recorded domain are absent.
    """
    out: dict[str, tuple[float, float]] = {}
    for m in models.values():
        dom = domain_of(m)
        if dom is None:
            continue
        for i, name in enumerate(dom.variables):
            (factor,) = parse_term(name)
            out.setdefault(factor.name, (float(dom.centre[i]), float(dom.high[i] - dom.low[i])))
    return out
