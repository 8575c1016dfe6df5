"""excite.design (issue 31 item 11): PRBS, multisine and Gaussian command sequences for a real robot.

Each kind has its amplitude, band and length; the CSV and the bags (ROS 1, ROS 2 sqlite3, ROS 2
MCAP) read back through ingest.topics as the same commands at the same times; the simulator's
signals, now in plugins/excitation.py, are byte for byte those of before the move.
"""

from __future__ import annotations

import hashlib

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext
from pipeline.config import pipeline_from_dict
from pipeline.errors import DataError
from pipeline.plugins import PluginManager
from pipeline.runner import Runner
from plugins.excitation import ExcitationSpec, signal
from plugins.excite.design import Design, commands
from plugins.excite.stages import DesignParams, excite_design

RATE, DURATION, BAND = 20.0, 120.0, (0.1, 2.0)


def in_band_power(x: np.ndarray, rate: float, band: tuple[float, float]) -> float:
    """Share of the signal's power (mean removed) at frequencies inside ``band``."""
    spectrum = np.abs(np.fft.rfft(x - x.mean())) ** 2
    f = np.fft.rfftfreq(len(x), 1 / rate)
    return float(spectrum[(f >= band[0]) & (f <= band[1])].sum() / spectrum.sum())


def design(kind: str, amplitude=(0.1, 0.5), **kw) -> dict[str, np.ndarray]:
    return commands(Design(ExcitationSpec(kind, amplitude, BAND), RATE, DURATION, seed=3, **kw))


@pytest.mark.parametrize("kind", ["prbs", "multisine", "gaussian"])
def test_length_and_time_of_each_kind(kind):
    c = design(kind)
    assert len(c["t"]) == round(DURATION * RATE) == 2400
    assert np.allclose(np.diff(c["t"]), 1 / RATE)


def test_prbs_is_binary_at_the_amplitude_with_the_band_setting_its_hold():
    c = design("prbs", offset=(0.2, 0.0))
    assert set(np.round(c["v"], 12)) == {0.1, 0.3} and set(np.round(c["omega"], 12)) == {-0.5, 0.5}
    switches = np.count_nonzero(np.diff(c["r_omega"]))
    mean_hold = len(c["t"]) / (switches + 1)
    assert mean_hold == pytest.approx(RATE / (2 * BAND[1]), rel=0.2)  # 5 ticks: a clock of 1 / (2 f_high)


def test_multisine_has_its_peak_and_no_power_outside_the_band():
    c = design("multisine")
    assert np.abs(c["r_v"]).max() == pytest.approx(0.1) and np.abs(c["r_omega"]).max() == pytest.approx(0.5)
    assert in_band_power(c["r_omega"], RATE, BAND) > 0.999


def test_gaussian_has_its_standard_deviation_and_no_power_outside_the_band():
    c = design("gaussian", amplitude=(0.05, 0.2))
    assert c["r_v"].std() == pytest.approx(0.05) and c["r_omega"].std() == pytest.approx(0.2)
    assert in_band_power(c["r_v"], RATE, BAND) > 0.999
    assert in_band_power(design("prbs")["r_v"], RATE, (BAND[1], RATE / 2)) > 0.05  # a PRBS is not band-limited


def test_refused_designs_name_what_to_change():
    with pytest.raises(DataError, match=r"omega: \|offset\| \+ peak = 1.5 exceeds the limit 1.2"):
        excite_design({}, DesignParams(kind="gaussian", amplitude=[0.1, 0.5], rate=20, duration=10,
                                       limits=[0.5, 1.2]), SimpleContext())
    with pytest.raises(DataError, match="above the Nyquist rate 10 Hz"):
        excite_design({}, DesignParams(amplitude=[0.1, 0.5], band=[0.1, 12], rate=20, duration=10), SimpleContext())


@pytest.mark.parametrize("bag", ["ros1", "ros2", "mcap"])
def test_the_csv_and_the_bag_read_back_as_the_commands(tmp_path, bag):
    pm = PluginManager(load_entry_points=False)
    stages = [{"id": "cmds", "uses": "excite.design",
               "with": {"kind": "gaussian", "amplitude": [0.05, 0.3], "band": [0.05, 1.0], "rate": 10,
                        "duration": 30, "offset": [0.2, 0.0], "bag": bag, "start": 100.0}}]
    p = pipeline_from_dict({"name": "ex", "stages": stages}, pm, base_dir=tmp_path)
    Runner(p, pm).run()
    runner = Runner(p, pm)
    key = {s.stage_id: s.key for s in runner.plan()}["cmds"]
    cmds = runner.cache.load(key, "commands").df
    files = runner.cache.load(key, "files").df
    assert cmds.height == 300 and files["format"].to_list() == ["csv", bag]
    paths = dict(zip(files["format"], files["path"], strict=True))
    csv = pl.read_csv(paths["csv"])
    assert csv["v"].to_list() == cmds["v"].to_list() and csv["t"].to_list() == cmds["t"].to_list()
    back = pipeline_from_dict({"name": "back", "stages": [{"id": "log", "uses": "ingest.topics", "with": {
        "path": paths[bag], "clock": "/cmd_vel", "time_source": "log",
        "columns": {"v": "/cmd_vel.linear.x", "w": "/cmd_vel.angular.z"}}}]}, pm, base_dir=tmp_path)
    Runner(back, pm).run()
    r = Runner(back, pm)
    df = r.cache.load({s.stage_id: s.key for s in r.plan()}["log"], "table").df
    df = df.collect() if hasattr(df, "collect") else df
    assert df["v"].to_list() == cmds["v"].to_list() and df["w"].to_list() == cmds["omega"].to_list()
    assert np.allclose(df["t"].to_numpy() - 100.0, cmds["t"].to_numpy(), atol=1e-9)


# sha256[:16] of signal(ExcitationSpec(kind, (0.05, 0.4), (0.05, 1.0)), n, 0.25, default_rng(21)),
# recorded from plugins/scitos/excitation.py before the move (commit 354226b)
BEFORE_THE_MOVE = {
    ("prbs", 1): "9aadbb4ad8423fa6", ("prbs", 7): "d6dca084476310e3", ("prbs", 600): "291ff56659e8facf",
    ("prbs", 1001): "c40305fc429daa81", ("multisine", 1): "374708fff7719dd5", ("multisine", 7): "19a878f604916af0",
    ("multisine", 600): "3345c7e0e90bf4fe", ("multisine", 1001): "966d12babc8a7ce9",
    ("gaussian", 1): "374708fff7719dd5", ("gaussian", 7): "37cefb9e9dd0a23d", ("gaussian", 600): "d7436add40c7022b",
    ("gaussian", 1001): "f62e04f0d6047633",
}


@pytest.mark.parametrize(("kind", "n"), list(BEFORE_THE_MOVE))
def test_the_simulators_signals_are_byte_identical_after_the_move(kind, n):
    x = signal(ExcitationSpec(kind, (0.05, 0.4), (0.05, 1.0)), n, 0.25, np.random.default_rng(21))
    assert hashlib.sha256(x.tobytes()).hexdigest()[:16] == BEFORE_THE_MOVE[(kind, n)]
