"""The narmax.validate stage, called directly with a SimpleContext."""

import math

import numpy as np
import polars as pl
import pytest
from pydantic import ValidationError

from pipeline import DataError, SimpleContext, StageSpec
from plugins.errors import InputError
from plugins.narmax.model import Model
from plugins.narmax.plugin import pipe_register_stages
from plugins.narmax.stages import ValidateParams, models_to_table, narmax_validate
from plugins.narmax.validation.validate import select_validation
from tests.plugins.narmax.conftest import perception_data

# the perception models of the paper's Table 5
PERCEPTION = [
    Model("d", ("1", "d(k-1)", "v(k-1)"), np.array([0.21, 1.05, -2.25])),
    Model("alpha", ("alpha(k-1)", "omega(k-1)"), np.array([1.03, 0.3])),
    Model("beta", ("beta(k-1)", "alpha(k-1)"), np.array([0.96, -0.1])),
]




def run(models, df, **params):
    ctx = SimpleContext(files_dir=params.pop("tmp_path"))
    tables = [models_to_table(m) for m in models] if isinstance(models, list) else [models]
    return narmax_validate({"models": tables, "data": _table(df)}, ValidateParams(**params), ctx), ctx


def _table(df):
    from pipeline import Table

    return Table(df)


@pytest.mark.slow
def test_noise_free_free_run_is_exact_and_tables_have_their_columns(tmp_path):
    df = perception_data()
    out, ctx = run(PERCEPTION, df, tmp_path=tmp_path, correlation_tests=False)
    metrics = out["metrics"].df
    assert metrics.columns[:3] == ["output", "mode", "against"]
    assert {"n", "mae", "mae_se", "rmse", "rrse", "r2", "spearman", "spearman_p"} <= set(metrics.columns)
    assert metrics.height == 6  # 3 outputs x 2 modes
    assert metrics["n"].to_list() == [6 * 39] * 6  # the first sample of each episode is the reset
    assert metrics["mae"].max() < 1e-12
    assert metrics["r2"].min() == pytest.approx(1.0)
    assert out["per_episode"].df.height == 6 * 6
    pred = out["predictions"].df
    assert pred.columns == ["episode", "k", "output", "actual", "predicted", "mode"]
    assert pred.filter(pl.col("episode") == 0)["k"].min() == 1
    assert ctx.metrics["d.free_run.r2"] == pytest.approx(1.0)
    assert not ctx.warnings


def test_free_run_degrades_with_noise_more_than_one_step(tmp_path):
    df = perception_data(noise=0.02, seed=1)
    out, _ = run(PERCEPTION, df, tmp_path=tmp_path, correlation_tests=False, plot=False)
    m = {(r["output"], r["mode"]): r for r in out["metrics"].df.iter_rows(named=True)}
    for name in ("d", "alpha", "beta"):
        # one step: the error is about the measurement noise (it enters twice: in y and its lag)
        assert 0.01 < m[(name, "one_step")]["mae"] < 0.06
        assert m[(name, "free_run")]["spearman"] > 0.8
        assert m[(name, "free_run")]["spearman_p"] < 0.05


def test_split_by_rows_and_episodes_and_explicit_list():
    df = perception_data(n_episodes=4, n=10)
    last_half_rows = select_validation(df, "episode", fraction=0.5, part="last", by="rows")
    assert last_half_rows.group_by("episode").agg(pl.col("k").min())["k"].to_list() == [5] * 4
    first_quarter = select_validation(df, "episode", fraction=0.25, part="first", by="episodes")
    assert first_quarter["episode"].unique().to_list() == [0]
    last_half = select_validation(df, "episode", fraction=0.5, part="last")
    assert sorted(last_half["episode"].unique().to_list()) == [2, 3]
    assert select_validation(df, "episode", episodes=[1, 3])["episode"].unique().sort().to_list() == [1, 3]
    with pytest.raises(InputError, match=r"episode\(s\) 9 not in column 'episode'; it has 0, 1, 2, 3"):
        select_validation(df, "episode", episodes=[1, 9])
    one_recording = df.filter(pl.col("episode") == 0).drop("episode")
    assert select_validation(one_recording, None, fraction=0.3, by="rows")["k"].to_list() == [7, 8, 9]


def test_split_params_schema(tmp_path):
    df = perception_data(n_episodes=4, n=20)
    out, _ = run(PERCEPTION, df, tmp_path=tmp_path, episodes={"fraction": 0.5, "by": "rows"}, plot=False)
    pred = out["predictions"].df
    assert pred["k"].min() == 11  # rows 10..19 kept, the first of them is the reset
    assert pred["episode"].n_unique() == 4
    with pytest.raises(ValidationError, match="fraction"):
        ValidateParams(episodes={"fraction": 1.5})
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        ValidateParams(episodes={"fraction": 0.5, "half": "last"})
    with pytest.raises(ValidationError, match="needs an episode column"):
        ValidateParams(episode=None, episodes=[1, 2])
    with pytest.raises(ValidationError, match="mode"):
        ValidateParams(mode="simulate")


def test_missing_values_are_dropped_counted_and_split(tmp_path):
    df = perception_data(n_episodes=2, n=30)
    # no door detected in three scans of episode 0
    df = df.with_columns(
        pl.when((pl.col("episode") == 0) & pl.col("k").is_in([10, 11, 12])).then(None).otherwise(pl.col("d")).alias("d")
    )
    out, ctx = run(PERCEPTION, df, tmp_path=tmp_path, mode="free_run", plot=False)
    assert any("3 of 60 rows have a missing value" in w for w in ctx.warnings)
    pred = out["predictions"].df.filter((pl.col("output") == "d") & (pl.col("episode") == 0))
    # pieces k=0..9 and k=13..29, each restarting from its first real sample
    assert pred["k"].to_list() == [*range(1, 10), *range(14, 30)]
    assert pred["predicted"].abs().max() < 1e3
    assert pred["actual"].null_count() == 0
    assert ctx.metrics["segments"] == 3
    np.testing.assert_allclose(pred["predicted"].to_numpy(), pred["actual"].to_numpy(), atol=1e-12)


def test_reference_column_gives_the_imitation_spearman(tmp_path):
    """Section 3.4.1: a model of omega compared with the hard-wired controller's output."""
    rng = np.random.default_rng(2)
    n = 300
    alpha, beta = rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n)
    hard_wired = beta / 2 - alpha / 4
    df = pl.DataFrame(
        {
            "episode": np.repeat(np.arange(6), 50),
            "alpha": alpha,
            "beta": beta,
            "omega": hard_wired + rng.normal(0, 0.05, n),  # the logged command, noisy
            "omega_hw": hard_wired,
        }
    )
    model = Model("omega", ("beta(k)", "alpha(k)"), np.array([0.5, -0.25]))
    out, ctx = run([model], df, tmp_path=tmp_path, mode="one_step", reference={"omega": "omega_hw"}, plot=False)
    metrics = out["metrics"].df
    assert metrics["against"].to_list() == ["omega", "omega_hw"]
    vs_hw = metrics.row(1, named=True)
    assert vs_hw["spearman"] == pytest.approx(1.0) and vs_hw["mae"] < 1e-15
    assert metrics.row(0, named=True)["spearman"] < 0.99
    assert ctx.metrics["omega.one_step.spearman_vs_omega_hw"] == pytest.approx(1.0)
    assert "reference" in out["predictions"].df.columns
    assert out["per_episode"].df.filter(pl.col("against") == "omega_hw").height == 6


def test_residual_tests_pass_a_right_model_and_flag_a_wrong_one(tmp_path):
    rng = np.random.default_rng(3)
    n = 2000
    u = rng.uniform(-1, 1, n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 0.5 * y[k - 1] + 0.8 * u[k - 1] + 0.4 * u[k - 2] ** 2
    y_meas = y + rng.normal(0, 0.02, n)  # output error: y itself stays noise-free in the loop
    eq_err = np.zeros(n)
    e = rng.normal(0, 0.02, n)
    for k in range(2, n):  # equation error: the model's residual is white noise
        eq_err[k] = 0.5 * eq_err[k - 1] + 0.8 * u[k - 1] + 0.4 * u[k - 2] ** 2 + e[k]
    df = pl.DataFrame({"episode": np.repeat([0, 1], n // 2), "y": eq_err, "u": u, "y_meas": y_meas})
    right = Model("y", ("y(k-1)", "u(k-1)", "u(k-2)^2"), np.array([0.5, 0.8, 0.4]))
    wrong = Model("y", ("y(k-1)", "u(k-1)", "1"), np.array([0.5, 0.8, 0.4 / 3]))  # u(k-2)^2 replaced by its mean
    ok, _ = run([right], df, tmp_path=tmp_path, plot=False, max_lag=10)
    tests = ok["residual_tests"].df
    assert tests.select("test", "input").rows() == [("ee", None), ("ue", "u"), ("e_eu", "u"), ("u2e", "u"), ("u2e2", "u")]
    assert tests["passed"].all(), tests.select("test", "max_abs", "p_count", "p_max")
    assert tests["band"][0] == pytest.approx(1.96 / math.sqrt(n - 4))  # 2 reset samples per episode
    bad, ctx = run([wrong], df, tmp_path=tmp_path, plot=False, max_lag=10)
    failed = bad["residual_tests"].df.filter(~pl.col("passed"))
    assert "u2e" in failed["test"].to_list()
    assert failed.filter(pl.col("test") == "u2e")["lag_at_max"].item() == 2
    assert ctx.metrics["residual_tests_failed"] == failed.height


@pytest.mark.slow
def test_plot_is_a_png_file_listed_in_a_file_column(tmp_path):
    out, _ = run(PERCEPTION, perception_data(n_episodes=3, n=25, noise=0.01), tmp_path=tmp_path)
    plot = out["plot"]
    assert plot.files == ("path",)
    path = plot.df["path"].item()
    assert path.startswith(str(tmp_path.resolve()))
    with open(path, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    no_plot, _ = run(PERCEPTION, perception_data(n_episodes=1), tmp_path=tmp_path / "b", plot=False)
    assert no_plot["plot"].df.height == 0 and no_plot["plot"].df.columns == ["path"]


def test_models_from_several_tables_and_bad_inputs(tmp_path):
    df = perception_data(n_episodes=2, n=10)
    both = models_to_table(PERCEPTION[:2])  # one table, two outputs
    ctx = SimpleContext(files_dir=tmp_path)
    out = narmax_validate(
        {"models": [both, models_to_table(PERCEPTION[2])], "data": _table(df)}, ValidateParams(plot=False), ctx
    )
    assert out["metrics"].df["output"].unique(maintain_order=True).to_list() == ["d", "alpha", "beta"]
    with pytest.raises(DataError, match="output 'd' is modelled twice"):
        narmax_validate({"models": [both, both], "data": _table(df)}, ValidateParams(), ctx)
    with pytest.raises(DataError, match=r"missing column\(s\) omega"):
        narmax_validate({"models": [both], "data": _table(df.drop("omega"))}, ValidateParams(), ctx)
    with pytest.raises(DataError, match="no episode column 'run'"):
        narmax_validate({"models": [both], "data": _table(df)}, ValidateParams(episode="run"), ctx)
    loop = [Model("a", ("b(k)",), np.array([1.0])), Model("b", ("a(k)",), np.array([1.0]))]
    with pytest.raises(DataError, match="algebraic loop"):
        narmax_validate(
            {"models": [models_to_table(loop)], "data": _table(pl.DataFrame({"episode": [0], "a": [1.0], "b": [1.0]}))},
            ValidateParams(),
            ctx,
        )


def test_stage_is_registered_with_its_inputs_and_outputs():
    specs: list[StageSpec] = []
    pipe_register_stages(specs.append)
    (spec,) = [s for s in specs if s.name == "narmax.validate"]
    assert spec.outputs[0] == "metrics"
    assert spec.outputs == ("metrics", "per_episode", "predictions", "residual_tests", "plot", "domain")
    assert [(i.name, i.many) for i in spec.input_specs] == [("models", True), ("data", False)]
    for name, field in ValidateParams.model_fields.items():
        assert field.description, name
