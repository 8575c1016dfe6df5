"""Coefficients refined on the simulation error, by multiple shooting over a growing horizon.

A refinement on the free run over whole episodes stalls: from least-squares coefficients of
a lightly damped system the long free run is a rough, nearly flat function of the
coefficients far from the optimum (and infinite where the run diverges). Multiple shooting
cuts every segment into windows of ``h`` samples, each reset from the real data at its start,
so the objective is the ``h``-step simulation error: smooth for small ``h``, the free-run
error as ``h`` reaches the segment length. The horizon grows by ``GROWTH`` from
``max(4 L, 16)`` (``L`` the model's largest lag) until it covers the longest segment, each
stage starting from the previous solution (Gauss-Newton with Levenberg damping,
``scipy.optimize.least_squares``). The Jacobian is by forward differences, every perturbed
coefficient set simulated side by side in one compiled loop (``compile_free_run(symbolic=True)``).

The caller decides whether a refinement is kept (``narmax.ope`` keeps it only when the
held-out free-run error falls).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from plugins.narmax.model import Model
from plugins.narmax.simulation.prediction import Segments, compile_free_run, set_max_lag, variables

GROWTH = 8
#: Residual of a sample whose simulation is not finite (a large, finite penalty keeps the solver going).
DIVERGED = 1e3


def _jacobian(batch, step: np.ndarray):
    """Forward-difference Jacobian of ``batch``'s residuals, every perturbed set simulated side by side."""
    def jac(z: np.ndarray) -> np.ndarray:
        r = batch(np.vstack([z, z + np.diag(step)]))
        return ((r[1:] - r[0]) / step[:, None]).T
    return jac


def windows(seg: Segments, horizon: int, lag: int) -> Segments:
    """Every segment cut into windows of ``horizon`` scored samples, each preceded by its ``lag`` reset samples."""
    series = []
    for s in range(seg.n):
        n = int(seg.lengths[s])
        for start in range(lag, n, horizon):
            lo, hi = start - lag, min(start + horizon, n)
            if hi - start > 0:
                series.append({v: a[lo:hi, s] for v, a in seg.data.items()})
    return Segments.from_arrays(series)


def _batched_residuals(models: Mapping[str, Model], seg: Segments, lag: int, scale: Mapping[str, float]):
    """A function mapping coefficient sets ``X`` (P, p) to scaled simulation residuals (P, n_res)."""
    outs = list(models)
    sizes = [len(models[o].terms) for o in outs]
    run = compile_free_run(models, symbolic=True)
    names = variables(models)
    mask = seg.valid()
    mask[:lag] = False
    T, n = seg.horizon, seg.n

    def residuals(X: np.ndarray) -> np.ndarray:
        P = X.shape[0]
        buffers = []
        for v in names:
            a = np.tile(seg.data[v], (1, P))
            if v in models:
                a[lag:] = np.nan
            buffers.append(a)
        parts = np.split(X, np.cumsum(sizes)[:-1], axis=1)
        coefs = {o: [np.repeat(p[:, t], n) for t in range(p.shape[1])] for o, p in zip(outs, parts, strict=True)}
        with np.errstate(all="ignore"):
            run(buffers, lag, T, coefs)
        res = []
        for o in outs:
            pred = buffers[names.index(o)].reshape(T, P, n)
            r = (pred - seg.data[o][:, None, :]) / scale[o]
            res.append(np.where(mask[:, None, :], r, 0.0).transpose(1, 0, 2)[:, mask])
        out = np.concatenate(res, axis=1)
        return np.where(np.isfinite(out), np.clip(out, -DIVERGED, DIVERGED), DIVERGED)

    return residuals


def _linear_form(models: Mapping[str, Model]) -> list[tuple[str, str, int]] | None:
    """For one linear model (constant, lagged output, lagged inputs, no lag 0 of the output): per term
    ``(kind, variable, lag)`` with kind ``const``, ``ar`` or ``x``; None for any other model set."""
    if len(models) != 1:
        return None
    (out, m), = models.items()
    form = []
    for term in m.factors:
        if not term:
            form.append(("const", "", 0))
        elif len(term) == 1 and term[0].power == 1 and (term[0].name != out or term[0].lag > 0):
            f = term[0]
            form.append(("ar" if f.name == out else "x", f.name, f.lag))
        else:
            return None
    return form


class _LinearShooting:
    """The windows' free runs of a linear model as one IIR filter (``lfilter``), with its exact Jacobian.

    Window columns start from zero filter state; over the first ``lag`` rows the forcing is
    chosen so the filter reproduces the real samples (the reset), after them it is the
    constant and input part of the model, so the rows after ``lag`` are the free run. With
    ``A(q) = 1 - sum_i a_i q^-i`` the sensitivities are filters too: ``d y / d a_i`` is ``1 / A``
    applied to the run delayed by ``i`` (from the first free-run row on), ``d y / d b`` is ``1 / A``
    applied to the term's regressor; all of them go through one ``lfilter`` call.
    """

    def __init__(self, out: str, seg: Segments, lag: int, scale: float, form):
        self.form, self.lag, self.scale = form, lag, scale
        self.na = max([lg for k, _, lg in form if k == "ar"], default=0)
        T = seg.horizon
        self.y = np.nan_to_num(seg.data[out])
        self.mask = seg.valid()
        self.mask[:lag] = False
        self.g = []  # per term: its regressor from the first free-run row on (zero over the reset)
        for kind, v, lg in form:
            g = np.zeros_like(self.y)
            if kind == "const":
                g[lag:] = 1.0
            elif kind == "x":
                g[lag:] = np.nan_to_num(seg.data[v][lag - lg:T - lg])
            self.g.append(g)

    def _a(self, x: np.ndarray) -> np.ndarray:
        a = np.zeros(self.na + 1)
        a[0] = 1.0
        for t, (kind, _, lg) in enumerate(self.form):
            if kind == "ar":
                a[lg] -= x[t]
        return a

    def simulate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from scipy.signal import lfilter

        a = self._a(x)
        forcing = np.zeros_like(self.y)
        for t, (kind, _, _) in enumerate(self.form):
            if kind != "ar":
                forcing += x[t] * self.g[t]
        head = min(self.lag, self.y.shape[0])  # the reset: the filter's output equals the data here
        forcing[:head] = self.y[:head]
        for i in range(1, min(self.na, head - 1) + 1):
            forcing[i:head] += a[i] * self.y[: head - i]
        with np.errstate(all="ignore"):
            return (lfilter([1.0], a, forcing, axis=0) if self.na else forcing), a

    def residuals(self, x: np.ndarray) -> np.ndarray:
        sim, _ = self.simulate(x)
        r = ((sim - self.y) / self.scale)[self.mask]
        return np.where(np.isfinite(r), np.clip(r, -DIVERGED, DIVERGED), DIVERGED)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        from scipy.signal import lfilter

        sim, a = self.simulate(x)
        sim = np.nan_to_num(sim, nan=0.0, posinf=0.0, neginf=0.0)
        S = np.zeros((*self.y.shape, len(self.form)))
        for t, (kind, _, lg) in enumerate(self.form):
            if kind == "ar":
                S[self.lag:, :, t] = sim[self.lag - lg:sim.shape[0] - lg]
            else:
                S[:, :, t] = self.g[t]
        with np.errstate(all="ignore"):
            J = lfilter([1.0], a, S, axis=0) if self.na else S
        J = J[self.mask] / self.scale
        return np.where(np.isfinite(J), np.clip(J, -1e12, 1e12), 0.0)


def _linear_residuals(models: Mapping[str, Model], seg: Segments, lag: int, scale: Mapping[str, float], form):
    """:func:`_batched_residuals` for a linear model (one filter per coefficient set, :class:`_LinearShooting`)."""
    (out, _), = models.items()
    shoot = _LinearShooting(out, seg, lag, scale[out], form)
    return lambda X: np.vstack([shoot.residuals(x) for x in X])


def refine_by_shooting(models: Mapping[str, Model], seg: Segments, max_nfev: int = 6,
                       horizon: int | None = None) -> dict[str, Model]:
    """The model set with all coefficients refined together on the simulation error over ``seg`` (module docstring).

    ``horizon`` is the first stage's window length (default ``max(4 L, 16)``); a start already
    near the optimum (refined on most of the same data) can begin at the full length.
    """
    from scipy.optimize import least_squares as scipy_lsq

    outs = list(models)
    lag = set_max_lag(models)
    valid = seg.valid()
    valid[:lag] = False
    scale = {o: float(np.std(seg.data[o][valid])) or 1.0 for o in outs}
    x = np.concatenate([models[o].coefficients for o in outs])
    if x.size == 0 or seg.n == 0:
        return dict(models)
    horizon = horizon or max(4 * lag, 16)
    longest = int(seg.lengths.max())
    while True:
        cut = windows(seg, horizon, lag)
        form = _linear_form(models)
        if form is not None:  # exact Jacobian by filtering (linear models: the F-16 case)
            shoot = _LinearShooting(outs[0], cut, lag, scale[outs[0]], form)
            fun, jac = shoot.residuals, shoot.jacobian
        else:
            batch = _batched_residuals(models, cut, lag, scale)
            fun, jac = (lambda z, b=batch: b(z[None, :])[0]), _jacobian(batch, 1e-6 * np.maximum(np.abs(x), 1e-3))
        x = scipy_lsq(fun, x, jac=jac, method="trf", x_scale="jac", max_nfev=max_nfev).x
        if horizon >= longest - lag:
            break
        horizon *= GROWTH
    parts = np.split(x, np.cumsum([len(models[o].terms) for o in outs])[:-1])
    return {o: models[o].replace(coefficients=p, std_errors=None) for o, p in zip(outs, parts, strict=True)}
