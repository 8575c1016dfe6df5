"""scitos.simulate / scitos.compare end to end: closed loops, determinism, MCAP read-back."""

from pathlib import Path

import numpy as np
import polars as pl
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from pipeline import DataError, SimpleContext
from plugins.narmax.model import Model
from plugins.narmax.stages import models_to_table
from plugins.scitos.stages import CompareParams, SimulateParams, scitos_compare, scitos_simulate


@pytest.fixture(scope="module")
def hardwired(tmp_path_factory):
    ctx = SimpleContext(files_dir=tmp_path_factory.mktemp("hw"))
    return scitos_simulate({}, SimulateParams(), ctx), ctx


def optimised_models(k: float = 10.0):
    """Table 4: v = d/K, omega = beta/2 - alpha/4, as a model table."""
    return models_to_table(
        [
            Model("v", ("d(k)",), [1.0 / k]),
            Model("omega", ("beta(k)", "alpha(k)"), [0.5, -0.25]),
        ],
        meta={"inputs": ["d", "alpha", "beta"]},
    )


@pytest.mark.slow
def test_hardwired_controller_passes_the_door_from_every_region_a_start(hardwired):
    out, ctx = hardwired
    ep = out["episodes"].df
    assert ep.height == 23
    assert ep["success"].all(), ep.filter(~ep["success"])
    assert all(len(d) == 1 and d[0] < 20.0 for d in ep["deviation_cm"].to_list())
    s = out["summary"].df
    assert s["success_rate"][0] == 1.0
    assert s["ci_low_cm"][0] <= s["median_deviation_cm"][0] <= s["ci_high_cm"][0]
    assert ctx.metrics["success_rate"] == 1.0
    # about 100 ticks per episode, every 250 ms, ground truth beside the features used
    ticks = out["ticks"].df
    assert ticks.height == ep["n_scans"].sum()
    assert np.allclose(np.diff(ticks.filter(ticks["episode"] == 0)["t"].to_numpy()), 0.25)
    det = ticks.filter(ticks["detected"])
    assert np.median(np.abs(det["d"] - det["gt_d"])) < 0.02
    # the command is the hard-wired law of the features (before limits, which it never reaches)
    np.testing.assert_allclose(det["v"], det["d"] / 40 + 0.1, atol=1e-12)
    np.testing.assert_allclose(det["omega"], det["beta"] / 2 - det["alpha"] / 4, atol=1e-12)
    assert Path(out["plot"].df["path"][0]).stat().st_size > 10_000


def test_mcap_logs_read_back_with_independent_readers(hardwired):
    out, _ = hardwired
    path = Path(out["logs"].df["path"][0])
    n = out["episodes"].df["n_scans"][0]
    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {
            "/scan": n,
            "/cmd_vel": n,
            "/ground_truth/pose": n,
            "/tf": n,
            "/tf_static": 1,
        }
        scan_conn = [c for c in reader.connections if c.topic == "/scan"]
        for conn, _, raw in reader.messages(connections=scan_conn):
            msg = reader.deserialize(raw, conn.msgtype)
            assert msg.header.frame_id == "laser"
            assert len(msg.ranges) == 682
            assert msg.angle_max == pytest.approx(
                msg.angle_min + 681 * msg.angle_increment, abs=1e-6
            )
            break
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes  # indexed
        schemas = {s.name: s.data.decode() for s in summary.schemas.values()}
        assert "MSG: std_msgs/Header" in schemas["sensor_msgs/msg/LaserScan"]
        assert "MSG: builtin_interfaces/Time" in schemas["sensor_msgs/msg/LaserScan"]
        ticks = out["ticks"].df.filter(out["ticks"].df["episode"] == 0)
        cmds = [m.decoded_message for m in reader.iter_decoded_messages(topics=["/cmd_vel"])]
        np.testing.assert_allclose([c.linear.x for c in cmds], ticks["v"])
        np.testing.assert_allclose([c.angular.z for c in cmds], ticks["omega"])


def test_same_seed_gives_identical_logs(tmp_path):
    params = SimulateParams(episodes=2, seed=5, plot=False)
    a = scitos_simulate({}, params, SimpleContext(files_dir=tmp_path / "a"))
    b = scitos_simulate({}, params, SimpleContext(files_dir=tmp_path / "b"))
    for pa, pb in zip(a["logs"].df["path"], b["logs"].df["path"], strict=True):
        assert Path(pa).read_bytes() == Path(pb).read_bytes()
    assert a["ticks"].df.equals(b["ticks"].df)
    c = scitos_simulate(
        {},
        SimulateParams(episodes=2, seed=6, plot=False, log=False),
        SimpleContext(files_dir=tmp_path),
    )
    assert not c["ticks"].df.equals(a["ticks"].df)


def test_optimised_controller_passes_the_narrow_pair(tmp_path):
    params = SimulateParams(
        scenario="two_doors",
        controller="model",
        v_equilibrium=0.1,
        episodes=12,
        log=False,
        plot=False,
    )
    out = scitos_simulate({"models": [optimised_models()]}, params, SimpleContext(files_dir=tmp_path))
    ep = out["episodes"].df
    assert ep["success"].all(), ep.filter(~ep["success"])
    assert all(len(d) == 2 for d in ep["deviation_cm"].to_list())
    assert out["summary"].df.height == 2
    ticks = out["ticks"].df.filter(out["ticks"].df["detected"])
    np.testing.assert_allclose(ticks["v"], np.maximum(ticks["d"] / 10, 0.1), atol=1e-12)


def test_blind_mode_uses_perception_models_after_the_first_scan(tmp_path):
    perception = models_to_table(
        [  # exact-ish discrete kinematics at dt = 0.25 for small angles
            Model("d", ("d(k-1)", "v(k-1)"), [1.0, -0.25]),
            Model("alpha", ("alpha(k-1)", "omega(k-1)"), [1.0, 0.25]),
            Model("beta", ("beta(k-1)",), [1.0]),
        ]
    )
    params = SimulateParams(controller="blind", episodes=3, log=False, plot=False, max_time=20)
    out = scitos_simulate(
        {"models": [optimised_models(40.0), perception]}, params, SimpleContext(files_dir=tmp_path)
    )
    t = out["ticks"].df.filter(out["ticks"].df["episode"] == 0)
    d = t["d"].to_numpy()
    v = t["v"].to_numpy()
    np.testing.assert_allclose(d[1:], d[:-1] - 0.25 * v[:-1])  # the model, not the scan


def test_model_controller_without_models_is_an_error(tmp_path):
    with pytest.raises(DataError, match="needs model tables"):
        scitos_simulate(
            {}, SimulateParams(controller="model", episodes=1), SimpleContext(files_dir=tmp_path)
        )
    bad = models_to_table([Model("omega", ("x(k)",), [1.0])])
    with pytest.raises(DataError, match="reads \\['x'\\]"):
        scitos_simulate(
            {"models": [bad]},
            SimulateParams(controller="model", episodes=1),
            SimpleContext(files_dir=tmp_path),
        )


def test_params_are_checked_up_front():
    with pytest.raises(ValueError, match="no such scenario"):
        SimulateParams(scenario="atlantis")
    with pytest.raises(ValueError, match="no start region 'C'"):
        SimulateParams(region="C")
    with pytest.raises(ValueError, match="door widths must be > 0"):
        SimulateParams(door_width=-1.0)


def test_compare_gives_u_test_and_medians(hardwired, tmp_path):
    out, _ = hardwired
    opt = scitos_simulate(
        {"models": [optimised_models()]},
        SimulateParams(controller="model", v_equilibrium=0.1, log=False, plot=False),
        SimpleContext(files_dir=tmp_path),
    )
    res = scitos_compare({"a": out["episodes"], "b": opt["episodes"]}, CompareParams(), SimpleContext())
    assert res["n_a"][0] == 23 and res["n_b"][0] == 23
    assert 0.0 <= res["p_value"][0] <= 1.0
    assert res["ci_low_a_cm"][0] <= res["median_a_cm"][0] <= res["ci_high_a_cm"][0]


def test_command_noise_excites_the_commands_deterministically(tmp_path):
    base = {"episodes": 2, "seed": 4, "log": False, "plot": False}

    def ticks(**extra):
        out = scitos_simulate({}, SimulateParams(**base, **extra), SimpleContext(files_dir=tmp_path))
        t = out["ticks"].df.filter(pl.col("detected"))
        return t["v"].to_numpy(), t["d"].to_numpy()

    v, d = ticks()
    assert np.allclose(v, d / 40 + 0.1, rtol=0, atol=1e-12)  # noise-free: exactly the hard-wired law
    noisy_v, noisy_d = ticks(command_noise=(0.03, 0.15))
    residual = noisy_v - (noisy_d / 40 + 0.1)
    assert 0.01 < residual.std() < 0.06  # the commands now carry the demonstrator's variability
    again_v, _ = ticks(command_noise=(0.03, 0.15))
    assert np.array_equal(noisy_v, again_v)
    with pytest.raises(ValueError):
        SimulateParams(command_noise=(-0.1, 0.0))
