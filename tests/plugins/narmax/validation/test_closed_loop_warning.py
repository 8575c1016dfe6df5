"""narmax.ope says when its data look closed-loop, and records each model's training domain."""

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext, Table
from plugins.narmax.model import models_from_table
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors
from plugins.narmax.validation.domain import Domain
from plugins.narmax.validation.training_record import domain_of

scitos = pytest.importorskip("plugins.scitos.stages")
PERCEPTION = {"inputs": ["v", "omega"], "output": ["d", "alpha", "beta"], "degree": 1, "input_lags": [1],
              "output_lags": 1}


def identify(data: pl.DataFrame, reg: dict, ope: dict | None = None):
    ctx = SimpleContext()
    regs = narmax_regressors({"data": Table(data)}, RegressorsParams(**reg), ctx)
    return narmax_ope({"regressors": regs}, OpeParams(**{"selection": "one_step", **(ope or {"criterion": "bic", "max_terms": 6})}), ctx), ctx


@pytest.fixture(scope="module")
def hardwired(tmp_path_factory):
    ctx = SimpleContext(files_dir=tmp_path_factory.mktemp("sim"))
    out = scitos.scitos_simulate({}, scitos.SimulateParams(episodes=4, log=False, plot=False), ctx)
    return out["ticks"].df.select("episode", "k", "d", "alpha", "beta", "v", "omega")


def closed_loop_warnings(ctx) -> list[str]:
    return [w for w in ctx.warnings if "look closed-loop" in w]


def test_fires_on_the_hard_wired_runs(hardwired):
    _, ctx = identify(hardwired, PERCEPTION)
    warned = closed_loop_warnings(ctx)
    assert any("input v:" in w for w in warned) and any("input omega:" in w for w in warned)
    assert all("excite" in w and "instruments" in w for w in warned)
    assert ctx.metrics["closed_loop.v"] > 0.99  # the command's innovation is the controller's reading of the scan


def test_quiet_on_open_loop_data(hardwired):
    rng = np.random.default_rng(0)
    open_loop = hardwired.with_columns(v=pl.Series(rng.uniform(0.1, 0.3, hardwired.height)),
                                       omega=pl.Series(rng.uniform(-0.5, 0.5, hardwired.height)))
    _, ctx = identify(open_loop, PERCEPTION)
    assert closed_loop_warnings(ctx) == []


def test_threshold_one_disables_it(hardwired):
    _, ctx = identify(hardwired, PERCEPTION, {"criterion": "bic", "max_terms": 6, "closed_loop_threshold": 1})
    assert closed_loop_warnings(ctx) == []


def test_every_model_records_its_training_domain(hardwired):
    out, _ = identify(hardwired, {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2})
    models = models_from_table(out["model"])
    omega = domain_of(models["omega"])
    assert isinstance(omega, Domain) and set(omega.variables) == {"alpha(k)", "beta(k)"}
    train = hardwired.drop_nulls()
    assert omega.low[omega.variables.index("alpha(k)")] == pytest.approx(train["alpha"].min())
    assert omega.n_train == train.height
    # the training rows are inside, a view the runs never had is outside
    inside = train.select("alpha", "beta").to_numpy() if omega.variables[0] == "alpha(k)" else \
        train.select("beta", "alpha").to_numpy()
    assert omega.outside(inside).mean() < 0.02
    assert omega.outside(np.array([[3.0, 3.0]])).all()


def test_domain_can_be_left_out(hardwired):
    out, _ = identify(hardwired, {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2},
                      {"criterion": "bic", "domain": False})
    assert all(domain_of(m) is None for m in models_from_table(out["model"]).values())


def test_validate_reports_the_share_outside_the_domain_per_episode(hardwired):
    from plugins.narmax.stages import ValidateParams, narmax_validate

    out, _ = identify(hardwired, {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2})
    far = hardwired.with_columns(pl.col("alpha") + 2.5, pl.col("episode") + 100)  # views the runs never had
    data = pl.concat([hardwired, far])
    ctx = SimpleContext()
    result = narmax_validate({"models": [out["model"]], "data": Table(data)},
                          ValidateParams(mode="one_step", plot=False, correlation_tests=False), ctx)
    shares = result["domain"].df.filter(pl.col("output") == "omega")
    inside = shares.filter(~pl.col("episode").cast(pl.Int64).ge(100))["outside_domain"]
    outside = shares.filter(pl.col("episode").cast(pl.Int64).ge(100))["outside_domain"]
    assert inside.max() < 0.05 and outside.min() > 0.9
    warned = [w for w in ctx.warnings if "outside the model's training domain" in w and "'omega'" in w]
    assert warned and "4 of 8 validation episodes" in warned[0]
    assert 0.4 < ctx.metrics["omega.outside_domain"] < 0.6


@pytest.mark.slow
def test_quiet_on_a_base_that_tracks_independent_commands(tmp_path):
    """Issue 31: a plant that follows its commands (first-order lags, commands held 0.5-2 s, chosen
    independently of the robot) is open loop; its past outputs explain 89-99.9% of each lagged command's
    variance, which the old R^2 check called closed-loop. Its past adds nothing beyond the command's own past."""
    from plugins.ingest.stages import IngestTopicsParams, ingest_topics
    from plugins.table.stages import ResampleParams, table_resample
    from tests.data.own_robot.make_response_bag import write_response_bag

    bag = write_response_bag(tmp_path / "response.bag", seconds=60.0, seed=3)
    log = ingest_topics({}, IngestTopicsParams(path=str(bag), clock="/odom", time_source="log", columns={
        "cmd_v": "/cmd_vel.linear.x", "cmd_w": "/cmd_vel.angular.z",
        "odom_v": "/odom.twist.twist.linear.x", "odom_w": "/odom.twist.twist.angular.z"}), SimpleContext())
    steps = table_resample({"table": Table(log.df.lazy().collect())}, ResampleParams(rate=20.0, rule="latest"),
                           SimpleContext()).df
    _, ctx = identify(steps, {"inputs": ["cmd_v", "cmd_w"], "output": ["odom_v", "odom_w"], "degree": 2,
                              "input_lags": [1, 2], "output_lags": 2})
    assert closed_loop_warnings(ctx) == []
