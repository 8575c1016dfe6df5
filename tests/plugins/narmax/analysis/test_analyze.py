"""narmax.analyze: poles, time constants, damping, static gains, stability and the step response of known models."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline import DataError, SimpleContext
from plugins.narmax.analysis.analyze import analyze
from plugins.narmax.model import Model
from plugins.narmax.stages import AnalyzeParams, models_to_table, narmax_analyze


def model(output: str, terms: dict[str, float], **meta) -> Model:
    return Model(output, tuple(terms), np.array(list(terms.values())), meta=meta)


def test_a_second_order_model_has_its_poles_damping_and_natural_frequency():
    r, theta, b, dt = 0.9, 0.3, 0.5, 0.1
    m = model("y", {"y(k-1)": 2 * r * math.cos(theta), "y(k-2)": -r * r, "u(k-1)": b})
    result = analyze({"y": m}, {}, {}, 0, dt)
    s = complex(math.log(r), theta) / dt
    assert result.poles.height == 2
    assert result.poles["magnitude"].to_list() == pytest.approx([r, r])
    assert sorted(result.poles["imag"].to_list()) == pytest.approx([-r * math.sin(theta), r * math.sin(theta)])
    assert result.poles["natural_frequency"].to_list() == pytest.approx([abs(s)] * 2)
    assert result.poles["damping"].to_list() == pytest.approx([-s.real / abs(s)] * 2)
    assert result.poles["time_constant"].to_list() == pytest.approx([-dt / math.log(r)] * 2)
    gain = b / (1 - 2 * r * math.cos(theta) + r * r)
    assert result.metrics["y.u.static_gain"] == pytest.approx(gain)
    assert result.metrics["stable"] is True
    final = result.step.filter(pl.col("output") == "y")["response"].to_numpy()[-1]
    assert final == pytest.approx(gain, rel=1e-2)  # five time constants: within e^-5 of the gain
    assert result.step["t"][1] == pytest.approx(dt)


def test_a_nonlinear_model_is_linearised_at_its_equilibrium():
    m = model("y", {"y(k-1)": 0.5, "u(k-1)": 1.0, "u(k-1)^2": 0.2})
    result = analyze({"y": m}, {"u": 1.0}, {"u": 1e-4}, 200, None)
    gains = result.gains.row(0, named=True)
    assert gains["output_level"] == pytest.approx((1 + 0.2) / 0.5)  # y* = (u + 0.2 u^2) / (1 - 0.5)
    assert gains["static_gain"] == pytest.approx((1 + 0.4) / 0.5)  # dy*/du = (1 + 0.4 u) / 0.5
    assert result.step["response"][-1] == pytest.approx(gains["static_gain"], rel=1e-3)
    assert result.poles["time_constant"][0] == pytest.approx(-1 / math.log(0.5))  # in steps: no sample time


def test_coupled_outputs_at_the_same_step_and_an_input_that_does_not_act():
    models = {"a": model("a", {"a(k-1)": 0.5, "u(k-1)": 1.0}),
              "b": model("b", {"a(k)": 2.0, "b(k-1)": 0.3, "w(k-1)": 0.0})}
    result = analyze(models, {}, {}, 0, 0.05)
    assert result.metrics["b.u.static_gain"] == pytest.approx(2 * 2 / 0.7)
    assert result.metrics["a.w.static_gain"] == 0.0
    assert set(result.poles["output"]) == {"a", "b"}
    assert (result.step.filter(pl.col("input") == "w")["response"] == 0.0).all()  # exactly, not round-off


def test_an_unstable_model_is_said_to_be():
    result = analyze({"y": model("y", {"y(k-1)": 1.1, "u(k-1)": 1.0})}, {}, {}, 30, None)
    assert result.metrics["stable"] is False and result.metrics["spectral_radius"] == pytest.approx(1.1)
    assert any("unstable" in n for n in result.notes)


def test_the_stage_writes_tables_a_figure_and_metrics(tmp_path: Path):
    table = models_to_table([model("y", {"y(k-1)": 0.8, "u(k-1)": 0.4})], {"sample_time": 0.05})
    ctx = SimpleContext(files_dir=tmp_path)
    out = narmax_analyze({"models": [table]}, AnalyzeParams(), ctx)
    assert ctx.metrics["y.time_constant"] == pytest.approx(-0.05 / math.log(0.8))
    assert ctx.metrics["y.u.static_gain"] == pytest.approx(2.0)
    assert set(out) == {"poles", "gains", "step", "plot"}
    assert Path(out["plot"].df["path"][0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(DataError, match="nope not a variable"):
        narmax_analyze({"models": [table]}, AnalyzeParams(operating_point={"nope": 1.0}), ctx)
