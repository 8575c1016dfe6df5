"""Issue 31: a warning of the held-out search (one search for all outputs) is printed once, not once per output."""

from __future__ import annotations

import dataclasses

import numpy as np
import polars as pl

import plugins.narmax.selection.choice as choice
from pipeline import SimpleContext, Table
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors


def test_a_search_warning_is_printed_once_for_two_outputs(monkeypatch):
    rng = np.random.default_rng(5)
    n = 600
    u, w = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    a, b = np.zeros(n), np.zeros(n)
    for k in range(1, n):
        a[k] = 0.7 * a[k - 1] + 0.3 * u[k - 1] + 0.01 * rng.normal()
        b[k] = 0.5 * b[k - 1] + 0.5 * w[k - 1] + 0.01 * rng.normal()
    data = pl.DataFrame({"episode": np.repeat(["e0", "e1", "e2"], n // 3), "u": u, "w": w, "a": a, "b": b})
    real = choice.search_from

    def warned(*args, **kw):
        found = real(*args, **kw)
        return dataclasses.replace(found, warnings=[*found.warnings, "the search says so"])

    monkeypatch.setattr(choice, "search_from", warned)
    regs = narmax_regressors({"data": Table(data)}, RegressorsParams(inputs=["u", "w"], output=["a", "b"], degree=1,
                                                                    input_lags=[1], output_lags=1), SimpleContext())
    ctx = SimpleContext()
    narmax_ope({"regressors": regs}, OpeParams(selection="held_out", generators=["one_step", "simulation"]), ctx)
    assert ctx.warnings.count("the search says so") == 1
