"""scitos.simulate with a designed excitation: the signal is independent of the state, logged
beside the applied command, runs are stopped short of walls and counted, bad settings name the field."""

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from pydantic import ValidationError

from pipeline import SimpleContext
from plugins.excitation import ExcitationSpec, signal
from plugins.narmax.model import Model
from plugins.narmax.stages import models_to_table
from plugins.scitos.robot import clearance
from plugins.scitos.stages import SimulateParams, scitos_simulate
from plugins.scitos.world import load_world

EXCITATION = {"kind": "gaussian", "amplitude": [0.03, 0.3], "band": [0.0, 0.5], "seed": 5}
POSE = ["x", "y", "theta", "d", "alpha", "beta", "v", "omega"]


def _run(tmp_path, name: str, models=None, **kw):
    ctx = SimpleContext(files_dir=tmp_path / name)
    params = SimulateParams(episodes=3, plot=False, **kw)
    return scitos_simulate({"models": models} if models else {}, params, ctx), ctx


def _law():
    """Another controller as a model table: v = d/10, omega = 0.6 beta - 0.3 alpha."""
    models = [Model("v", ("d(k)",), [0.1]), Model("omega", ("beta(k)", "alpha(k)"), [0.6, -0.3])]
    return models_to_table(models, meta={"inputs": ["d", "alpha", "beta"]})


@pytest.fixture(scope="module")
def excited(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("excited")
    return {
        "seed1": _run(tmp, "a", seed=1, excitation=EXCITATION),
        "seed2": _run(tmp, "b", seed=2, excitation=EXCITATION),
        "model": _run(tmp, "c", models=[_law()], controller="model", seed=1, excitation=EXCITATION),
        "plain": _run(tmp, "d", seed=1),
    }


def test_the_signal_depends_on_its_seed_only_not_on_the_state_or_the_controller(excited):
    spec = ExcitationSpec("gaussian", (0.03, 0.3), (0.0, 0.5))
    from numpy.random import SeedSequence, default_rng

    expected = [signal(spec, 241, 0.25, default_rng(s)) for s in SeedSequence(5).spawn(3)]  # 60 s / 0.25 + 1
    runs = [excited[k][0]["ticks"].df for k in ("seed1", "seed2", "model")]
    assert not np.allclose(runs[0].filter(runs[0]["episode"] == 0)["x"][:5], runs[1].filter(runs[1]["episode"] == 0)["x"][:5])
    for ticks in runs:
        for e in range(3):
            ep = ticks.filter(ticks["episode"] == e)
            got = ep.select("excitation_v", "excitation_omega").to_numpy()
            np.testing.assert_array_equal(got, expected[e][: ep.height])
    # the two controllers run different closed loops from the same starts under the same signal
    a, c = runs[0], runs[2]
    assert not np.allclose(a.filter(a["episode"] == 0)["v"][:40], c.filter(c["episode"] == 0)["v"][:40])


def test_applied_command_is_the_demonstrators_plus_the_signal_within_the_limits(excited):
    ticks = excited["seed1"][0]["ticks"].df
    v = np.clip(ticks["demonstrator_v"] + ticks["excitation_v"], 0.0, 0.6)
    w = np.clip(ticks["demonstrator_omega"] + ticks["excitation_omega"], -1.5, 1.5)
    np.testing.assert_allclose(ticks["v"], v, atol=1e-12)
    np.testing.assert_allclose(ticks["omega"], w, atol=1e-12)
    det = ticks.filter(ticks["detected"])  # the demonstrator is the hard-wired law of the scan
    np.testing.assert_allclose(det["demonstrator_omega"], det["beta"] / 2 - det["alpha"] / 4, atol=1e-12)
    assert np.std(ticks["excitation_omega"].to_numpy()) > 0.2


def test_logs_carry_demonstrator_and_excitation_topics_only_when_excited(excited):
    out, _ = excited["seed1"]
    ticks = out["ticks"].df.filter(out["ticks"].df["episode"] == 0)
    with Path(out["logs"].df["path"][0]).open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        msgs: dict[str, list] = {}
        for _, channel, _, ros in reader.iter_decoded_messages(topics=["/cmd_vel", "/demonstrator/cmd_vel", "/excitation"]):
            msgs.setdefault(channel.topic, []).append(ros.angular.z)
    np.testing.assert_allclose(msgs["/cmd_vel"], ticks["omega"])
    np.testing.assert_allclose(msgs["/demonstrator/cmd_vel"], ticks["demonstrator_omega"])
    np.testing.assert_allclose(msgs["/excitation"], ticks["excitation_omega"])
    plain, _ = excited["plain"]
    assert "excitation_omega" not in plain["ticks"].df.columns
    with Path(plain["logs"].df["path"][0]).open("rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert topics == {"/tf_static", "/tf", "/ground_truth/pose", "/scan", "/cmd_vel"}


def test_a_zero_excitation_leaves_the_runs_unchanged(tmp_path, excited):
    zero = {**EXCITATION, "amplitude": [0.0, 0.0], "stop_distance": 0.0}
    out, _ = _run(tmp_path, "z", seed=1, excitation=zero)
    plain = excited["plain"][0]
    assert out["episodes"].df["outcome"].to_list() == plain["episodes"].df["outcome"].to_list() == ["success"] * 3
    np.testing.assert_array_equal(out["ticks"].df.select(POSE).to_numpy(), plain["ticks"].df.select(POSE).to_numpy())


def test_runs_that_would_come_close_to_a_wall_are_stopped_and_counted(tmp_path):
    out, ctx = _run(tmp_path, "s", seed=1, excitation={**EXCITATION, "stop_distance": 0.3})
    ep, summary = out["episodes"].df, out["summary"].df
    assert ep["outcome"].to_list() == ["stopped"] * 3 and ep["stopped"].all()
    assert summary["stopped"][0] == 3 and summary["successes"][0] == 0 and summary["collisions"][0] == 0
    assert any("3 of 3 episodes were stopped" in w for w in ctx.warnings)
    # every pose it reached keeps the base 0.3 m clear of the walls
    ticks = out["ticks"].df
    gap = clearance(load_world("door").segments, ticks["x"].to_numpy(), ticks["y"].to_numpy())
    assert gap.min() >= 0.30 + 0.3 - 1e-9


@pytest.mark.parametrize(
    ("excitation", "field", "message"),
    [
        ({"amplitude": [0.0, 0.6]}, "amplitude", "3 standard deviations .* exceeds the robot's limit 1.5"),
        ({"kind": "prbs", "amplitude": [0.7, 0.0]}, "amplitude", "exceeds the robot's limit 0.6"),
        ({"amplitude": [0.0, 0.3], "band": [0.0, 3.0]}, "band", "above the Nyquist rate 2 Hz"),
        ({"amplitude": [0.0, 0.3], "band": [0.5, 0.2]}, "band", "0 <= low < high"),
    ],
)
def test_bad_excitation_settings_are_config_errors_naming_the_field(excitation, field, message):
    with pytest.raises(ValidationError, match=message) as err:
        SimulateParams(excitation=excitation)
    assert err.value.errors()[0]["loc"] == ("excitation", field)


def test_amplitude_limit_follows_the_robot():
    """3 sigma of 0.6 rad/s is 1.8: beyond the default omega_max of 1.5 and a robot's 1.7, within one's 2.0."""
    accepted = SimulateParams(excitation={"amplitude": [0.0, 0.6]}, robot={"omega_max": 2.0})
    assert accepted.excitation.amplitude == (0.0, 0.6)
    for robot, limit in (({}, "1.5"), ({"omega_max": 1.7}, "1.7")):
        with pytest.raises(ValidationError, match=f"excitation of omega: .* exceeds the robot's limit {limit},"):
            SimulateParams(excitation={"amplitude": [0.0, 0.6]}, robot=robot)
