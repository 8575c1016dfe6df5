"""Designed excitation: test signals added to a controller's commands, independent of the state.

In a closed loop the commands are functions of what the robot sees, so data logged under a
fixed controller cannot separate the effect of an action from the state that caused it (the
perception models of the paper's Table 5 then learn the loop, not the plant). The standard
remedy of system identification (Ljung 1999, ch. 13; Pintelon and Schoukens 2012, ch. 2) is an
external signal r(k) added to the command, u(k) = C(x(k)) + r(k), drawn before the run and
independent of everything the robot senses. Three classic signals, each with an amplitude and
a frequency band per command:

``prbs``
    A random binary signal: +-amplitude, held for a random number of ticks whose mean sets the
    band (a clock of ``1 / (2 f_high)``), the signal of choice for linear-in-the-input plants:
    the most power for a given peak.
``multisine``
    A sum of sines on the run's frequency grid inside the band with random phases, scaled so its
    peak is the amplitude; the spectrum is flat in the band and zero outside it.
``gaussian``
    White Gaussian noise filtered to the band (an ideal filter in the frequency domain), scaled to
    a standard deviation equal to the amplitude: excites amplitudes as well as frequencies, which
    nonlinear (polynomial) models need.

A published library module (numpy only, no engine, no plugin): the simulator's ``excitation:``
(:mod:`plugins.scitos`) adds these signals to its controller's commands, and ``excite.design``
(:mod:`plugins.excite`) writes them as a command sequence to replay on a real robot.

Every signal is a function of the seed and the tick only: the same seed gives the same signal,
whatever the robot does, which is what makes it an instrument (:mod:`plugins.narmax.estimation.
instrumental` can use the logged excitation as the instrument of an IV estimate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plugins.errors import InputError

KINDS = ("prbs", "multisine", "gaussian")


@dataclass(frozen=True)
class ExcitationSpec:
    """One test signal per command, ``(v, omega)``.

    ``amplitude`` is the peak (prbs, multisine) or the standard deviation (gaussian) per command,
    in its units (m/s, rad/s); ``band`` the frequency band in Hz, shared by both commands, with
    ``0 <= low < high <= 1 / (2 dt)`` (the Nyquist rate of the control period).
    """

    kind: str = "prbs"
    amplitude: tuple[float, float] = (0.0, 0.0)
    band: tuple[float, float] = (0.0, 1.0)

    def check(self, dt: float, limits: tuple[float, float] | None = None) -> None:
        """Raise :class:`InputError` when the signal cannot be generated or driven."""
        if self.kind not in KINDS:
            raise InputError(f"excitation kind must be one of {', '.join(KINDS)}; got {self.kind!r}")
        low, high = self.band
        nyquist = 0.5 / dt
        if not 0.0 <= low < high:
            raise InputError(f"excitation band must satisfy 0 <= low < high (Hz); got {list(self.band)}")
        if high > nyquist * (1 + 1e-12):
            raise InputError(
                f"excitation band {list(self.band)} Hz reaches above the Nyquist rate {nyquist:g} Hz of the "
                f"control period dt = {dt:g} s; lower its upper edge to at most {nyquist:g}"
            )
        if any(a < 0 for a in self.amplitude):
            raise InputError(f"excitation amplitudes must be >= 0; got {list(self.amplitude)}")
        if limits is not None:
            peak = self.amplitude if self.kind != "gaussian" else tuple(3 * a for a in self.amplitude)
            for name, a, lim in zip(("v", "omega"), peak, limits, strict=True):
                if a > lim:
                    what = "3 standard deviations" if self.kind == "gaussian" else "the amplitude"
                    raise InputError(
                        f"excitation of {name}: {what} ({a:g}) exceeds the robot's limit {lim:g}, so the "
                        f"signal cannot be driven; lower the amplitude below {lim / (3 if self.kind == 'gaussian' else 1):g}"
                    )


def signal(spec: ExcitationSpec, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """The excitation for ``n`` ticks of period ``dt``: an ``(n, 2)`` array of (dv, domega).

    Drawn from ``rng`` alone, so it is independent of the run's state.
    """
    out = np.zeros((n, 2))
    if n == 0:
        return out
    for j, amplitude in enumerate(spec.amplitude):
        if amplitude > 0:
            out[:, j] = amplitude * _UNIT[spec.kind](n, dt, spec.band, rng)
    return out


def _prbs(n: int, dt: float, band: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """+-1 held for geometric run lengths of mean ``1 / (2 f_high dt)`` ticks (at least one)."""
    mean_hold = max(1.0, 1.0 / (2.0 * band[1] * dt))
    p_switch = 1.0 / mean_hold
    switches = rng.random(n) < p_switch
    switches[0] = False
    start = 1.0 if rng.random() < 0.5 else -1.0
    return start * np.where(np.cumsum(switches) % 2 == 0, 1.0, -1.0)


def _band_bins(n: int, dt: float, band: tuple[float, float]) -> np.ndarray:
    freqs = np.fft.rfftfreq(n, dt)
    bins = np.nonzero((freqs >= band[0]) & (freqs <= band[1]) & (freqs > 0))[0]
    if bins.size == 0:  # a run too short for the band's resolution: the bin nearest the band
        centre = 0.5 * (band[0] + band[1])
        bins = np.array([max(1, int(np.argmin(np.abs(freqs - centre))))]) if freqs.size > 1 else bins
    return bins


def _multisine(n: int, dt: float, band: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """Random-phase multisine on the run's frequency grid inside ``band``, peak 1."""
    bins = _band_bins(n, dt, band)
    if bins.size == 0:
        return np.zeros(n)
    spectrum = np.zeros(n // 2 + 1, dtype=complex)
    spectrum[bins] = np.exp(2j * np.pi * rng.random(bins.size))
    x = np.fft.irfft(spectrum, n)
    peak = np.abs(x).max()
    return x / peak if peak > 0 else x


def _gaussian(n: int, dt: float, band: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """White Gaussian noise through an ideal band-pass filter, standard deviation 1."""
    bins = _band_bins(n, dt, band)
    white = np.fft.rfft(rng.standard_normal(n))
    spectrum = np.zeros_like(white)
    spectrum[bins] = white[bins]
    x = np.fft.irfft(spectrum, n)
    sd = x.std()
    return x / sd if sd > 0 else x


_UNIT = {"prbs": _prbs, "multisine": _multisine, "gaussian": _gaussian}
