"""A noise model that cannot diverge: repair a non-invertible moving average, and never simulate worse than NARX.

Extended least squares can return a noise part whose residual recursion is unstable (issue 21:
``noise_lags: 2`` on the F-16 data warned that the residuals diverge) and a process part chosen
jointly with it that diverges in a free run (the noise terms took over what a process term
did). Two rules, applied to every NARMAX model:

1. **Invertible moving average.** The linear noise terms ``c_j e(k-j)`` form the polynomial
   ``C(z) = 1 + c_1 z^-1 + ... + c_n z^-n``. Its roots on or outside the unit circle are
   reflected to ``1 / conj(root)`` (the spectral factor with the same spectrum shape, the
   textbook repair), so the residual filter ``1 / C`` is stable; a reflected polynomial's new
   lags become terms. Nonlinear noise terms are left as they are. The warning names the
   roots' moduli.
2. **No worse than NARX.** The process part's free run over the training segments is compared
   with that of the NARX model selected on the same data by the same rules; when it is worse,
   the NARX model is returned with a warning saying so. That rule compares selections, so it
   is ``identification/noise_model.py``'s (:func:`~plugins.narmax.identification.noise_model.no_worse_than_narx`);
   this module holds rule 1.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from plugins.narmax.terms import NOISE, format_term, parse_term
from plugins.narmax.types import Selection


def _linear_noise(sel: Selection) -> dict[int, int]:
    """Lag -> index into ``sel.terms`` of each linear noise term ``e(k-j)``."""
    out = {}
    for i, t in enumerate(sel.terms):
        f = parse_term(t)
        if len(f) == 1 and f[0].name == NOISE and f[0].power == 1:
            out[f[0].lag] = i
    return out


def invertible(sel: Selection) -> tuple[Selection, str | None]:
    """Rule 1 of the module docstring: the selection with its moving average's outside roots reflected."""
    lin = _linear_noise(sel)
    if not lin:
        return sel, None
    n = max(lin)
    c = np.zeros(n + 1)
    c[0] = 1.0
    for lag, i in lin.items():
        c[lag] = sel.coefficients[i]
    roots = np.roots(c)
    bad = np.abs(roots) >= 1.0
    if not bad.any():
        return sel, None
    fixed = roots.copy()
    fixed[bad] = 1.0 / np.conj(roots[bad])
    new = np.real(np.poly(fixed))
    terms, coefs, errs = list(sel.terms), np.array(sel.coefficients, dtype=float), np.array(sel.std_errors, dtype=float)
    err = np.array(sel.err, dtype=float)
    for lag in range(1, n + 1):
        if lag in lin:
            coefs[lin[lag]] = new[lag]
            errs[lin[lag]] = np.nan
        elif abs(new[lag]) > 1e-12:
            terms.append(format_term([(NOISE, lag)]))
            coefs, errs, err = np.r_[coefs, new[lag]], np.r_[errs, np.nan], np.r_[err, np.nan]
    moduli = ", ".join(f"{m:.3g}" for m in np.abs(roots[bad]))
    warning = (f"output {sel.output!r}: the noise model's moving average was not invertible (root moduli {moduli} "
               ">= 1); its roots were reflected into the unit circle (1/conj(root)), the process terms kept")
    return replace(sel, terms=terms, coefficients=coefs, std_errors=errs, err=err), warning
