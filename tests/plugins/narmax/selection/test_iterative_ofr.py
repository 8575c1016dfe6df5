"""Issue 33: the structure mode, iterative OFR (Guo, Guo and Billings 2015) with the extended BIC."""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import SimpleContext, Table
from plugins.narmax.model import Model
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors
from plugins.narmax.terms import canonical, format_term, parse_term

S2_TRUE = {"y(k-1)*u(k-1)", "y(k-2)", "u(k-2)^2", "y(k-2)*u(k-2)^2"}


def piroddi_s2(n: int, seed: int) -> pl.DataFrame:
    """Piroddi and Spinelli (2003) S2: y = 0.7 y1 u1 - 0.5 y2 + 0.6 u2^2 - 0.7 y2 u2^2 + e, sigma 0.063."""
    rng = np.random.default_rng([21, seed])
    u, e, y = rng.uniform(-1, 1, n), rng.normal(0, 0.063, n), np.zeros(n)
    for k in range(2, n):
        y[k] = 0.7 * y[k - 1] * u[k - 1] - 0.5 * y[k - 2] + 0.6 * u[k - 2] ** 2 - 0.7 * y[k - 2] * u[k - 2] ** 2 + e[k]
    return pl.DataFrame({"u": u, "y": y})


def terms(df: pl.DataFrame, **ope) -> tuple[set[str], Model]:
    spec = {"inputs": ["u"], "output": "y", "degree": 3, "input_lags": [1, 2, 3], "output_lags": 3}
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**spec), SimpleContext())
    m = Model.from_table(narmax_ope({"regressors": regs}, OpeParams(**ope), SimpleContext())["model"])
    return {format_term(canonical(parse_term(t))) for t in m.terms}, m


def test_structure_mode_recovers_the_err_misleading_s2_system_where_one_step_bic_does_not():
    df = piroddi_s2(1000, 0)
    truth = {format_term(canonical(parse_term(t))) for t in S2_TRUE}
    one_step, _ = terms(df, selection="one_step")
    structure, m = terms(df, selection="structure")
    assert one_step != truth  # BIC keeps spurious terms on 84 candidates
    assert structure == truth
    assert m.meta["selection"] == "structure"
    np.testing.assert_allclose(m.coefficient("y(k-2)"), -0.5, atol=0.05)
