"""Estimators: the coefficients of the chosen terms, least squares (as selected) or instrumental variables."""

from __future__ import annotations

import dataclasses

from plugins.errors import InputError
from plugins.narmax.estimation.instrumental import refit_with_instruments
from plugins.narmax.types import CandidateTable, Estimator, InstrumentalFit, Selection

#: Below this smallest canonical correlation the instruments are weak (a warning says so).
WEAK_INSTRUMENTS = 0.1


def estimate(data: CandidateTable, selections: list[Selection], estimator: Estimator
             ) -> tuple[list[Selection], list[str], dict[str, float]]:
    """The selections with ``estimator``'s coefficients, the warnings and the metrics it gives."""
    if not isinstance(estimator, InstrumentalFit):
        return selections, [], {}
    instruments = data.meta.get("instruments") or []
    if not instruments:
        raise InputError("estimator 'iv' needs instrument columns: add `instruments: [...]` (e.g. the excitation "
                         "column) to the narmax.regressors stage that feeds this one", source="regressors")
    out, notes, metrics = [], [], {}
    for s in selections:
        fit, n = refit_with_instruments(data.df, s.terms, s.output, instruments, degree=int(data.meta.get("degree", 1)))
        metrics[f"{s.output}.iv_strength"] = fit.strength
        if fit.strength < WEAK_INSTRUMENTS:
            notes.append(f"output {s.output!r}: weak instruments (smallest canonical correlation {fit.strength:.3f}): "
                         "the IV coefficients have a large variance; use a stronger excitation or more instrument lags")
        rss = float(fit.residuals @ fit.residuals)
        out.append(dataclasses.replace(s, coefficients=fit.coefficients, std_errors=fit.std_errors, rss=rss,
                                       sigma2=rss / max(n - len(s.terms), 1), n_samples=n))
    return out, notes, metrics
