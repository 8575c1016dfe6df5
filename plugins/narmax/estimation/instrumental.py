"""Instrumental-variable estimates of a selected structure: consistent where feedback biases least squares.

Least squares on ``y = X theta + e`` is consistent only when the regressors are uncorrelated
with the equation error. With coloured noise the lagged outputs in ``X`` correlate with ``e``;
in a closed loop the inputs do too, because the controller feeds the noise back into them
(Ljung 1999, sections 7.6 and 13.4; Soderstrom and Stoica 1989, ch. 8). An instrument matrix
``Z`` correlated with the regressors but not with the noise restores consistency:

    theta_IV = (X^T Z W Z^T X)^-1 X^T Z W Z^T y,   W = (Z^T Z)^-1

(two-stage least squares: the regressors' projection on the instruments replaces them; with as
many instruments as terms it is the basic IV estimate ``(Z^T X)^-1 Z^T y``). In a closed loop
the one signal that is independent of the noise is the external excitation added to the
commands (:mod:`plugins.excitation`), so it is the instrument of choice; delayed inputs
are valid instruments in open loop (the noise does not reach the input) and for a white
equation error.

This module takes the matrices; building ``X`` from the model's terms and ``Z`` from the
instrument columns is the caller's (:func:`instrument_matrix` builds a standard set).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations_with_replacement

import numpy as np
import polars as pl

from plugins.errors import InputError


@dataclass(frozen=True)
class IVFit:
    """An instrumental-variable fit: coefficients, their standard errors, and how strong the instruments are."""

    coefficients: np.ndarray  # (p,)
    std_errors: np.ndarray  # (p,)
    residuals: np.ndarray  # (n,) y - X theta
    # smallest canonical correlation between the regressors and the instruments, in [0, 1]:
    # near 0 means weak instruments and an estimate with a large variance
    strength: float


def iv_fit(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> IVFit:
    """Two-stage least-squares estimate of ``y ~ x`` with instruments ``z``.

    Parameters
    ----------
    x : (n, p) regressors of the selected terms
    y : (n,) target
    z : (n, q) instruments, ``q >= p``

    Raises :class:`InputError` with fewer instruments than terms, or when the instruments do not
    determine every coefficient (rank-deficient ``Z^T X``).
    """
    x, y, z = np.asarray(x, float), np.asarray(y, float), np.asarray(z, float)
    n, p = x.shape
    if z.shape[0] != n or y.shape[0] != n:
        raise InputError(f"IV: x, y and z need the same rows; got {n}, {y.shape[0]}, {z.shape[0]}")
    if z.shape[1] < p:
        raise InputError(f"IV needs at least as many instruments as terms: {z.shape[1]} instruments for {p} terms")
    qz, rz = np.linalg.qr(z)
    keep = np.abs(np.diag(rz)) > 1e-10 * max(1.0, np.abs(np.diag(rz)).max())
    qz = qz[:, keep]
    xhat_coef = qz.T @ x  # (q', p): the regressors in the instruments' orthonormal basis
    u, s, vt = np.linalg.svd(xhat_coef, full_matrices=False)
    col = np.linalg.norm(x, axis=0)
    col[col == 0] = 1.0
    if s.size < p or s[-1] <= 1e-10 * s[0]:
        raise InputError("IV: the instruments do not determine every coefficient (Z^T X is rank-deficient); "
                         "add instruments (more lags, or the excitation column) or drop terms")
    theta = vt.T @ ((u.T @ (qz.T @ y)) / s)
    residuals = y - x @ theta
    dof = max(n - p, 1)
    sigma2 = float(residuals @ residuals) / dof
    inv = (vt.T / s**2) @ vt  # (Xhat^T Xhat)^-1
    std = np.sqrt(np.maximum(np.diag(inv) * sigma2, 0.0))
    # canonical correlations between X and Z: singular values of Qx^T Qz
    qx, _ = np.linalg.qr(x)
    cc = np.linalg.svd(qx.T @ qz, compute_uv=False)
    return IVFit(theta, std, residuals, float(cc.min()) if cc.size else 0.0)


def lagged(column: np.ndarray, lags: tuple[int, ...], episode_starts: np.ndarray | None = None) -> np.ndarray:
    """``column`` at each lag as an ``(n, len(lags))`` matrix, NaN where a lag crosses an episode start."""
    column = np.asarray(column, float)
    n = column.size
    starts = np.zeros(n, dtype=np.int64) if episode_starts is None else np.asarray(episode_starts)
    pos = np.arange(n) - starts  # index within the episode
    out = np.full((n, len(lags)), np.nan)
    for j, lag in enumerate(lags):
        ok = pos >= lag
        out[ok, j] = column[np.nonzero(ok)[0] - lag]
    return out


def instrument_matrix(columns: list[np.ndarray], degree: int, constant: bool = True) -> np.ndarray:
    """A standard instrument set: every monomial up to ``degree`` of the instrument columns.

    For a polynomial model of degree ``l`` the instruments need the same degree, so that each
    term has a correlated instrument (Billings 2013, section 3.8).
    """
    base = np.column_stack(columns) if columns else np.empty((0, 0))
    n = base.shape[0]
    cols = [np.ones(n)] if constant else []
    for d in range(1, degree + 1):
        for combo in combinations_with_replacement(range(base.shape[1]), d):
            cols.append(np.prod(base[:, list(combo)], axis=1))
    return np.column_stack(cols)


def instrument_columns(names: list[str], lags: list[int]) -> list[str]:
    """The candidate-style names of the carried instrument columns: ``r(k-1)``, ``r(k-2)``, ..."""
    return [f"{n}(k)" if lag == 0 else f"{n}(k-{lag})" for n in names for lag in lags]


def refit_with_instruments(
    frame, terms: list[str], output: str, instruments: list[str], degree: int
) -> tuple[IVFit, int]:
    """The IV estimate of one output's selected ``terms`` from a candidate table ``frame``.

    ``instruments`` are column names of ``frame`` (carried by narmax.regressors); the instrument
    matrix holds every monomial of them up to ``degree`` (the model's), constant included.
    Rows with a missing instrument (its lag before the episode start) are left out; returns the
    fit and the number of rows used.
    """
    cols = [t for t in terms if t != "1"]
    data = frame.select([*dict.fromkeys([*cols, output, *instruments])])
    data = data.collect() if isinstance(data, pl.LazyFrame) else data
    data = data.drop_nulls()
    arr = {c: data[c].cast(pl.Float64).to_numpy() for c in data.columns}
    ok = np.all([np.isfinite(v) for v in arr.values()], axis=0) if arr else np.zeros(0, bool)
    x = np.column_stack([np.ones(int(ok.sum())) if t == "1" else arr[t][ok] for t in terms])
    z = instrument_matrix([arr[c][ok] for c in instruments], degree)
    return iv_fit(x, arr[output][ok], z), int(ok.sum())
