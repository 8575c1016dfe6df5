"""Identification from the simulator's hard-wired runs (scitos.simulate ticks)."""

import pytest

from pipeline import SimpleContext, Table
from plugins.narmax.model import models_from_table
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors

scitos = pytest.importorskip("plugins.scitos.stages")


@pytest.fixture(scope="module")
def ticks(tmp_path_factory):
    ctx = SimpleContext(files_dir=tmp_path_factory.mktemp("sim"))
    out = scitos.scitos_simulate({}, scitos.SimulateParams(episodes=6, log=False, plot=False), ctx)
    return out["ticks"].df


def identify(ticks, reg: dict, ope: dict):
    ctx = SimpleContext()
    regs = narmax_regressors({"data": Table(ticks)}, RegressorsParams(**reg), ctx)
    return narmax_ope({"regressors": regs}, OpeParams(**{"selection": "one_step", **ope}), ctx), ctx


def test_recovers_the_hardwired_controller_table_2(ticks):
    out, ctx = identify(ticks, {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2},
                        {"criterion": "bic"})
    models = models_from_table(out["model"])
    v, om = models["v"], models["omega"]
    assert set(v.terms) == {"d(k)", "1"} and set(om.terms) == {"beta(k)", "alpha(k)"}
    assert v.coefficient("d(k)") == pytest.approx(1 / 40, abs=1e-12)
    assert v.coefficient("1") == pytest.approx(1 / 10, abs=1e-12)
    assert om.coefficient("beta(k)") == pytest.approx(1 / 2, abs=1e-12)
    assert om.coefficient("alpha(k)") == pytest.approx(-1 / 4, abs=1e-12)
    # scans without a detected door have null features: dropped, and said so
    assert any("dropped" in w for w in ctx.warnings)


def test_closed_loop_commands_are_aliases_in_perception_models(ticks):
    """Table 5's regressors from hard-wired runs: v(k-1) is exactly d(k-1)/40 + 1/10, so it is
    reported as an alias instead of being fitted with a meaningless coefficient."""
    reg = {"inputs": ["v", "omega"], "output": ["d", "alpha", "beta"], "degree": 1, "input_lags": [1],
           "output_lags": 1}
    out, ctx = identify(ticks.select("episode", "k", "d", "alpha", "beta", "v", "omega"), reg,
                        {"criterion": "bic", "max_terms": 6})
    models = models_from_table(out["model"])
    assert models["d"].terms[0] == "d(k-1)" and models["d"].coefficient("d(k-1)") == pytest.approx(1.0, abs=0.02)
    aliases = out["aliases"].df.filter(out["aliases"].df["term"] == "v(k-1)")
    assert aliases.height >= 1
    assert set(aliases["combination"]) <= {"0.1*1 + 0.025*d(k-1)", "0.025*d(k-1) + 0.1*1"}
