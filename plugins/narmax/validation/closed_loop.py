"""Is this closed-loop data? How much of each input its past outputs explain.

Under a fixed feedback law the commands are functions of what the robot sees: in the paper's
hard-wired runs ``v = d/40 + 1/10`` and ``omega = beta/2 - alpha/4`` exactly. A model of how the
commands change perception, fitted to such data, cannot tell the effect of an action from that
of the state that caused it: the regressors ``v(k-1)`` and ``d(k-1)`` carry the same
information, OPE reports aliases, and the model it keeps learns the loop (Ljung 1999, section
13.4; Forssell and Ljung 1999). The check is the standard one: regress each input regressor on
the output-only candidates (every monomial of lagged outputs the candidate set has) and report
the share of its variance they explain. Near 1 the data are closed-loop for that input: excite
the commands with a signal independent of the state, or estimate with instruments.

That share cannot tell feedback from tracking (issue 31): when a plant follows its command, its
past outputs are a smoothed copy of the past commands, so they "explain" a slowly varying command
as well as a controller's law would. :func:`granger_feedback` asks the question that separates
them (Granger 1969; Caines and Chan 1975, feedback between stationary processes): do the outputs'
past values predict the input *beyond what the input's own past predicts*? The share it reports
is the partial R^2, the part of the variance the input's own past leaves unexplained (its
innovation) that the outputs' past explains, with the F-test of that gain. In open loop the
innovation of the command is independent of everything that came before it, so the share is
near 0 however well the plant tracks; under a feedback law the command's innovation is what the
controller computed from the latest outputs, so the share is near 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FeedbackShare:
    """One input regressor and the share of its variance the outputs' past explains."""

    regressor: str  # e.g. "omega(k-1)"
    explained: float  # R^2 in [0, 1] (granger_feedback: the partial R^2 beyond the input's own past)
    predictors: int  # how many output-only candidates were used
    p_value: float | None = None  # granger_feedback: the F-test of the outputs' past (None: not tested)


def feedback_shares(
    inputs: dict[str, np.ndarray], predictors: np.ndarray, predictor_names: Sequence[str] = ()
) -> list[FeedbackShare]:
    """R^2 of each input regressor on the output-only candidates (least squares with a constant).

    ``inputs`` maps a regressor name to its column (n,), ``predictors`` is ``(n, q)``; rows with a
    non-finite value anywhere are left out. An input that is constant explains nothing (share 0).
    """
    out: list[FeedbackShare] = []
    p = np.asarray(predictors, float)
    if p.ndim != 2 or p.shape[1] == 0:
        return out
    for name, u in inputs.items():
        u = np.asarray(u, float)
        ok = np.isfinite(u) & np.isfinite(p).all(axis=1)
        if ok.sum() <= p.shape[1] + 1:
            continue
        uu, pp = u[ok], p[ok]
        pp = np.column_stack([np.ones(uu.size), pp])
        total = float(((uu - uu.mean()) ** 2).sum())
        if total <= 1e-300:
            out.append(FeedbackShare(name, 0.0, p.shape[1]))
            continue
        coef, *_ = np.linalg.lstsq(pp, uu, rcond=None)
        resid = uu - pp @ coef
        out.append(FeedbackShare(name, float(np.clip(1.0 - (resid @ resid) / total, 0.0, 1.0)), p.shape[1]))
    return out


def _rss(y: np.ndarray, x: np.ndarray) -> float:
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    r = y - x @ coef
    return float(r @ r)


def granger_feedback(name: str, target: np.ndarray, own_past: np.ndarray, output_past: np.ndarray) -> FeedbackShare | None:
    """Do the outputs' past values predict an input beyond its own past? (a linear Granger test)

    Parameters
    ----------
    name : str
        The input's name, reported as ``FeedbackShare.regressor``.
    target : numpy.ndarray, shape (n,)
        The input at each sample.
    own_past : numpy.ndarray, shape (n, p)
        The inputs' own past values at each sample (the restricted model, with a constant).
    output_past : numpy.ndarray, shape (n, q)
        The outputs' values up to the sample (the extra regressors of the full model).

    Returns
    -------
    FeedbackShare or None
        ``explained`` is the partial R^2 ``1 - RSS_full / RSS_restricted`` in [0, 1] and
        ``p_value`` the F-test's ``P(F(q, n - p - q - 1) > f)``; None when fewer than
        ``p + q + 2`` rows are finite or the input is constant.
    """
    from scipy.stats import f as f_dist  # imported when testing: light start-up

    u, a, b = np.asarray(target, float), np.asarray(own_past, float), np.asarray(output_past, float)
    ok = np.isfinite(u) & np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    n, p, q = int(ok.sum()), a.shape[1], b.shape[1]
    if q == 0 or n <= p + q + 2 or np.ptp(u[ok]) == 0:
        return None
    restricted = np.column_stack([np.ones(n), a[ok]])
    rss_r = _rss(u[ok], restricted)
    rss_f = _rss(u[ok], np.column_stack([restricted, b[ok]]))
    if rss_r <= 1e-300 * n:  # the own past predicts the input exactly: nothing left to explain
        return FeedbackShare(name, 0.0, q, 1.0)
    dof = n - p - q - 1
    stat = ((rss_r - rss_f) / q) / max(rss_f / dof, 1e-300)
    return FeedbackShare(name, float(np.clip(1.0 - rss_f / rss_r, 0.0, 1.0)), q, float(f_dist.sf(stat, q, dof)))


def closed_loop_message(share: FeedbackShare, threshold: float) -> str:
    what = ("of what its own past leaves unexplained" if share.p_value is not None else "of its variance")
    return (
        f"the data look closed-loop for input {share.regressor}: past outputs explain "
        f"{100 * share.explained:.1f}% {what} (threshold {100 * threshold:g}%), so the model cannot "
        "separate the effect of this input from the state that caused it; excite the commands with a signal "
        "independent of the state (scitos.simulate's `excitation:`, or a designed experiment on the robot), "
        "or estimate with instruments (narmax.ope's `estimator: iv`)"
    )
