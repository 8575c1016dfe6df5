"""narmax.identify (regressors and TSQR fused, slice by slice) selects what regressors + ope select."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline import DataError, SimpleContext, Table
from pipeline.config import load_pipeline
from pipeline.plugins import get_plugin_manager
from pipeline.runner import Runner
from plugins.narmax.model import models_from_table
from plugins.narmax.stages import (
    IdentifyParams,
    OpeParams,
    RegressorsParams,
    narmax_identify,
    narmax_ope,
    narmax_regressors,
)

REG = {"inputs": ["u"], "output": ["y", "z"], "degree": 2, "input_lags": 2, "output_lags": 2}


def episodes(n_episodes: int = 7, n: int = 300, seed: int = 3) -> pl.DataFrame:
    """A two-output NARX system in episodes of different lengths, with a NaN that drops rows."""
    rng = np.random.default_rng(seed)
    parts = []
    for ep in range(n_episodes):
        m = n + 37 * ep
        u, y, z = rng.normal(size=m), np.zeros(m), np.zeros(m)
        for k in range(2, m):
            y[k] = 0.5 * y[k - 1] + 0.8 * u[k - 1] - 0.3 * u[k - 2] ** 2 + 0.01 * rng.normal()
            z[k] = 0.4 * z[k - 1] + 0.2 * y[k - 1] * u[k - 1] + 0.01 * rng.normal()
        if ep == 2:
            u[50] = np.nan
        parts.append(pl.DataFrame({"episode": f"ep{ep}", "u": u, "y": y, "z": z}))
    return pl.concat(parts)


def separate(df: pl.DataFrame, ope: dict) -> dict:
    ctx = SimpleContext()
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**REG), ctx)
    return narmax_ope({"regressors": regs}, OpeParams(algorithm="tsqr", **{"selection": "one_step", **ope}), ctx)


@pytest.mark.slow
@pytest.mark.parametrize("ope", [{"criterion": "bic"}, {"criterion": "n_terms", "n_terms": 4, "prune": "backward"}])
def test_fused_equals_regressors_then_tsqr(ope):
    df = episodes()
    want = models_from_table(separate(df, ope)["model"])
    ctx = SimpleContext()
    out = narmax_identify({"data": Table(df)}, IdentifyParams(regressors=REG, ope=ope, slice_rows=500), ctx)
    got = models_from_table(out["model"])
    assert ctx.metrics["slices"] > 3  # really sliced: several episodes per slice, none split
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**REG), SimpleContext())
    assert ctx.metrics["rows"] == regs.df.height and ctx.metrics["candidates"] == len(regs.meta["candidates"])
    for out_name in ("y", "z"):
        assert got[out_name].terms == want[out_name].terms
        np.testing.assert_allclose(got[out_name].coefficients, want[out_name].coefficients, rtol=1e-10, atol=1e-12)
    assert {"y(k-1)", "u(k-1)", "u(k-2)^2"} <= set(got["y"].terms)
    assert any("dropped" in w for w in ctx.warnings)  # the NaN row's lags, as narmax.regressors reports


def test_rejects_what_the_sliced_tsqr_cannot_do():
    with pytest.raises(ValueError, match="neither a noise model"):
        IdentifyParams(regressors=REG, ope={"noise_lags": 1})
    with pytest.raises(DataError, match="no usable rows"):
        narmax_identify({"data": Table(episodes(2, 20).with_columns(pl.lit(None, pl.Float64).alias("u")))},
                     IdentifyParams(regressors=REG), SimpleContext())


@pytest.mark.slow
def test_in_a_pipeline_with_worker_processes(tmp_path):
    """The slices are pickled to forkserver workers; results equal the separate stages of the same run."""
    df = episodes(5, 200)
    df.write_csv(tmp_path / "data.csv")
    (tmp_path / "pyproject.toml").touch()
    cfg = tmp_path / "p.yaml"
    cfg.write_text(f"""name: fused
stages:
  - {{id: data, uses: ingest.csv, with: {{path: {tmp_path / 'data.csv'}, episode: episode}}}}
  - {{id: fused, uses: narmax.identify, inputs: [data],
      with: {{regressors: {{inputs: [u], output: [y, z], degree: 2, input_lags: 2, output_lags: 2}}, slice_rows: 300}}}}
  - {{id: terms, uses: narmax.regressors, inputs: [data],
      with: {{inputs: [u], output: [y, z], degree: 2, input_lags: 2, output_lags: 2}}}}
  - {{id: model, uses: narmax.ope, inputs: [terms], with: {{algorithm: tsqr}}}}
""")
    pm = get_plugin_manager()
    summary = Runner(load_pipeline(cfg, pm), pm, jobs=2).run()
    paths = {s["id"]: s["outputs"]["model"]["path"] for s in summary["stages"] if s["id"] in ("fused", "model")}
    a, b = pl.read_parquet(paths["fused"]), pl.read_parquet(paths["model"])
    assert a["term"].to_list() == b["term"].to_list()
    np.testing.assert_allclose(a["coefficient"].to_numpy(), b["coefficient"].to_numpy(), rtol=1e-10, atol=1e-12)
