"""docs/own-logs.md's second path is true: on a bag of a base whose response to its commands is
known (first-order lags seen through a mis-scaled odometry, tests/data/own_robot/make_response_bag.py),
the committed config identifies that response from one recording and free-runs it on the held-out end."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from rosbags.rosbag1 import Reader

import pipeline
from pipeline.plugins import PluginManager
from plugins.narmax.model import Model
from plugins.narmax.validation.validate import ValidationSettings, validate
from tests.data.own_robot.make_response_bag import (
    SCALE_V,
    SCALE_W,
    STORE,
    TAU_V,
    TAU_W,
    true_arx,
    write_response_bag,
)

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "examples" / "robot_response.yaml"
COMMITTED = ROOT / "tests" / "data" / "own_robot" / "response.bag"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The example config run in a fresh project holding a freshly written bag."""
    project = tmp_path_factory.mktemp("robot_response")
    (project / "pyproject.toml").touch()
    (project / "configs" / "examples").mkdir(parents=True)
    shutil.copy(CONFIG, project / "configs" / "examples" / CONFIG.name)
    (project / "tests" / "data" / "own_robot").mkdir(parents=True)
    bag = write_response_bag(project / "tests" / "data" / "own_robot" / "response.bag")
    mp = pytest.MonkeyPatch()
    mp.chdir(project)  # the config names the bag relative to the repository root
    try:
        yield bag, pipeline.run(project / "configs" / "examples" / CONFIG.name,
                                pm=PluginManager(load_entry_points=False))
    finally:
        mp.undo()


def _messages(path: Path) -> list[tuple[str, str, int, np.ndarray]]:
    """Every message of a ROS 1 bag as (topic, type, log time, its numbers in field order)."""
    with Reader(path) as reader:
        return [(c.topic, c.msgtype, t, _numbers(STORE.deserialize_ros1(raw, c.msgtype)))
                for c, t, raw in reader.messages()]


def _numbers(msg) -> np.ndarray:
    """The numeric fields of a message, depth first (frame ids are checked by the type and topic)."""
    out: list[float] = []
    stack = [msg]
    while stack:
        value = stack.pop()
        if isinstance(value, int | float):
            out.append(float(value))
        elif isinstance(value, np.ndarray):
            out.extend(value.astype(float).tolist())
        elif hasattr(value, "__dataclass_fields__"):
            stack.extend(reversed([getattr(value, f) for f in value.__dataclass_fields__]))
    return np.array(out)


@pytest.mark.slow
def test_the_committed_bag_is_what_the_script_writes(run):
    """The same messages at the same times, numbers equal to the last bits of the maths library:
    the container's bytes (bz2 chunks) and the last bit of exp/cos vary with library versions."""
    bag, _ = run
    fresh, committed = _messages(bag), _messages(COMMITTED)
    assert [m[:3] for m in fresh] == [m[:3] for m in committed]
    for (topic, _, t, a), (_, _, _, b) in zip(fresh, committed, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=f"{topic} at {t}")


@pytest.mark.slow
def test_the_recording_is_split_in_time_not_validated_on_its_training_rows(run):
    _, result = run
    train, valid = result.table("split.train"), result.table("split.valid")
    assert train.height + valid.height == result.table("steps").height == 2400  # 120 s at 20 Hz
    assert train["t"].max() < valid["t"].min()
    assert valid.height == pytest.approx(0.3 * 2400, abs=1)


def test_ope_recovers_the_lags_and_the_odometry_scale(run):
    _, result = run
    model = result.table("response")
    truth = true_arx()
    for output, terms in truth.items():
        got = model.filter(pl.col("output") == output)
        assert set(got["term"]) == set(terms), output  # exactly the two true terms, nothing spurious
        for term, coefficient, se in got.select("term", "coefficient", "std_error").iter_rows():
            assert abs(coefficient - terms[term]) < 4 * se, (output, term)  # within 4 standard errors
    # what a user reads off the model: the time constant and the odometry's scale
    import math

    a = model.filter(pl.col("term") == "odom_v(k-1)")["coefficient"][0]
    b = model.filter(pl.col("term") == "cmd_v(k-1)")["coefficient"][0]
    assert -0.05 / math.log(a) == pytest.approx(0.30, rel=0.03)
    assert b / (1 - a) == pytest.approx(1.05, rel=0.03)


def test_free_run_on_the_held_out_end_is_plotted_and_close(run):
    _, result = run
    metrics = result.table("validate.metrics").filter(pl.col("mode") == "free_run")
    assert metrics.height == 2 and set(metrics["n"]) == {719}  # the held-out rows, minus the reset
    assert (metrics["rrse"] < 0.1).all()  # the disturbance is about 1% of the signals' spread
    plot = result.files("validate.plot")
    assert len(plot) == 1 and Path(plot[0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_run_prints_no_false_warning(run):
    """Issue 31: every run printed a false overlap warning (the time split's halves both count steps
    from 0) and closed-loop warnings for a plant that tracks independent commands. Both checks still
    fire where they should (tests/plugins/narmax/validation/test_overlap.py, test_closed_loop_warning.py)."""
    _, result = run
    warned = {s["id"]: s["warnings"] for s in result.summary["stages"] if s.get("warnings")}
    assert warned == {} and not result.summary.get("warnings")


def test_the_held_out_free_run_is_within_10_percent_of_the_true_plants(run):
    """The true plant (the generator's ARX at 20 Hz) free-run on the same held-out rows, the same reset,
    leaves the disturbance as its error; the identified model may leave at most 10% more (or less)."""
    _, result = run
    truth = {o: Model(o, tuple(terms), np.array(list(terms.values()))) for o, terms in true_arx().items()}
    true_metrics = validate(truth, result.table("split.valid"), ValidationSettings(modes=("free_run",), correlation_tests=False)).metrics
    ours = result.table("validate.metrics").filter(pl.col("mode") == "free_run")
    for output in truth:
        mine = ours.filter(pl.col("output") == output)["rrse"][0]
        best = true_metrics.filter(pl.col("output") == output)["rrse"][0]
        assert abs(mine - best) <= 0.1 * best, (output, mine, best)


def test_analyze_gives_the_plants_time_constants_and_static_gains(run):
    _, result = run
    poles = result.table("analyze.poles")
    gains = result.table("analyze.gains")
    assert poles["stable"].all() and (poles["imag"] == 0).all() and poles.height == 2  # two first-order lags
    tau = dict(poles.select("output", "time_constant").iter_rows())
    assert tau["odom_v"] == pytest.approx(TAU_V, rel=0.05) and tau["odom_w"] == pytest.approx(TAU_W, rel=0.05)
    gain = {(o, i): g for o, i, g in gains.select("output", "input", "static_gain").iter_rows()}
    assert gain[("odom_v", "cmd_v")] == pytest.approx(SCALE_V, rel=0.02)
    assert gain[("odom_w", "cmd_w")] == pytest.approx(SCALE_W, rel=0.02)
    assert gain[("odom_v", "cmd_w")] == gain[("odom_w", "cmd_v")] == 0.0  # no cross terms were selected
    assert result.meta("analyze.poles")["sample_time"] == 0.05  # read off the bag's clock
    plot = result.files("analyze.plot")
    assert len(plot) == 1 and Path(plot[0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
