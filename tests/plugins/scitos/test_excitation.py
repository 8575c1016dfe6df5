"""Designed excitation: spectrum, amplitude, determinism, independence from the state, bad settings."""

import numpy as np
import pytest

from plugins.errors import InputError
from plugins.excitation import KINDS, ExcitationSpec, signal

DT = 0.25


def _in_band_share(x: np.ndarray, band: tuple[float, float]) -> float:
    f = np.fft.rfftfreq(x.size, DT)
    power = np.abs(np.fft.rfft(x - x.mean())) ** 2
    return float(power[(f >= band[0]) & (f <= band[1])].sum() / power.sum())


@pytest.mark.parametrize("kind", ["multisine", "gaussian"])
def test_band_limited_signals_put_their_power_in_the_band(kind):
    band = (0.1, 0.5)
    x = signal(ExcitationSpec(kind, (0.05, 0.3), band), 4000, DT, np.random.default_rng(1))
    assert _in_band_share(x[:, 0], band) > 0.999
    assert _in_band_share(x[:, 1], band) > 0.999


def test_amplitudes_are_per_command():
    rng = np.random.default_rng(2)
    prbs = signal(ExcitationSpec("prbs", (0.05, 0.3), (0.0, 0.5)), 2000, DT, rng)
    assert set(np.round(np.abs(prbs[:, 0]), 12)) == {0.05} and set(np.round(np.abs(prbs[:, 1]), 12)) == {0.3}
    sine = signal(ExcitationSpec("multisine", (0.05, 0.3), (0.1, 1.0)), 2000, DT, rng)
    assert np.abs(sine).max(axis=0) == pytest.approx([0.05, 0.3])
    gauss = signal(ExcitationSpec("gaussian", (0.05, 0.3), (0.1, 1.0)), 2000, DT, rng)
    assert gauss.std(axis=0) == pytest.approx([0.05, 0.3])
    off = signal(ExcitationSpec("gaussian", (0.0, 0.3), (0.1, 1.0)), 100, DT, rng)
    assert not off[:, 0].any()


def test_prbs_switching_follows_the_band_edge():
    """The mean hold is 1 / (2 f_high dt) ticks: a lower edge of the band switches less often."""
    slow = signal(ExcitationSpec("prbs", (1.0, 1.0), (0.0, 0.25)), 20000, DT, np.random.default_rng(3))
    fast = signal(ExcitationSpec("prbs", (1.0, 1.0), (0.0, 2.0)), 20000, DT, np.random.default_rng(3))
    holds = lambda x: x.size / max(1, np.count_nonzero(np.diff(x)))  # noqa: E731
    assert holds(slow[:, 1]) == pytest.approx(8.0, rel=0.1)
    assert holds(fast[:, 1]) == pytest.approx(1.0, rel=0.1)


@pytest.mark.parametrize("kind", KINDS)
def test_signal_depends_on_the_seed_alone(kind):
    spec = ExcitationSpec(kind, (0.05, 0.3), (0.05, 1.0))
    a = signal(spec, 500, DT, np.random.default_rng(7))
    b = signal(spec, 500, DT, np.random.default_rng(7))
    c = signal(spec, 500, DT, np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_bad_settings_say_what_to_change():
    with pytest.raises(InputError, match="Nyquist rate 2 Hz.*at most 2"):
        ExcitationSpec("gaussian", (0.1, 0.1), (0.1, 3.0)).check(DT)
    with pytest.raises(InputError, match="exceeds the robot's limit 1.5"):
        ExcitationSpec("prbs", (0.1, 2.0), (0.0, 1.0)).check(DT, (0.6, 1.5))
    with pytest.raises(InputError, match="3 standard deviations"):
        ExcitationSpec("gaussian", (0.1, 0.6), (0.0, 1.0)).check(DT, (0.6, 1.5))
    with pytest.raises(InputError, match="one of prbs"):
        ExcitationSpec("chirp", (0.1, 0.1), (0.0, 1.0)).check(DT)
    with pytest.raises(InputError, match="low < high"):
        ExcitationSpec("prbs", (0.1, 0.1), (1.0, 0.5)).check(DT)
