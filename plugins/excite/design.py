"""A command sequence to replay on a real robot: the simulator's excitation signals, on their own.

MATLAB's ``idinput`` for a mobile base: ``n = round(duration * rate)`` ticks of the commands
``(v, omega) = offset + r(k)``, with ``r`` a PRBS, multisine or band-limited Gaussian signal of
:mod:`plugins.excitation` (the same code and the same seed rule as the simulator's
``excitation:``, so a signal designed here is the one a simulated run under the same spec gets).
An operating point ``offset`` (e.g. driving forward at 0.2 m/s) keeps a base with static friction
moving; ``limits`` refuses a design whose peak command ``|offset| + peak`` exceeds the base's
limits (for ``gaussian`` the peak is three standard deviations) rather than clipping it, which
would change its spectrum.

Library code: numpy only, errors are :class:`plugins.errors.InputError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plugins.errors import InputError
from plugins.excitation import ExcitationSpec, signal


@dataclass(frozen=True)
class Design:
    """What to generate: the signal, its rate (Hz) and length (s), seed, operating point and limits."""

    spec: ExcitationSpec
    rate: float
    duration: float
    seed: int = 0
    offset: tuple[float, float] = (0.0, 0.0)
    limits: tuple[float, float] | None = None

    def ticks(self) -> int:
        return int(round(self.duration * self.rate))


def peak(spec: ExcitationSpec) -> tuple[float, float]:
    """The largest excursion per command: the amplitude, three standard deviations for gaussian."""
    return tuple(3 * a if spec.kind == "gaussian" else a for a in spec.amplitude)  # type: ignore[return-value]


def check(design: Design) -> None:
    """Raise InputError for a design that cannot be generated or driven (names the value to change)."""
    if design.rate <= 0 or design.duration <= 0:
        raise InputError(f"rate and duration must be > 0; got rate {design.rate:g} Hz, duration {design.duration:g} s")
    if design.ticks() < 2:
        raise InputError(f"{design.duration:g} s at {design.rate:g} Hz is fewer than two commands; lengthen it")
    design.spec.check(1.0 / design.rate)
    if design.limits is None:
        return
    for name, off, top, lim in zip(("v", "omega"), design.offset, peak(design.spec), design.limits, strict=True):
        if abs(off) + top > lim:
            raise InputError(f"excitation of {name}: |offset| + peak = {abs(off) + top:g} exceeds the limit {lim:g}; "
                             f"lower the amplitude or the offset")


def commands(design: Design) -> dict[str, np.ndarray]:
    """``step``, ``t`` (s from the start), ``v``, ``omega`` and the signal alone ``r_v``, ``r_omega``."""
    check(design)
    n, dt = design.ticks(), 1.0 / design.rate
    r = signal(design.spec, n, dt, np.random.default_rng(design.seed))
    step = np.arange(n)
    return {"step": step, "t": step * dt, "v": design.offset[0] + r[:, 0], "omega": design.offset[1] + r[:, 1],
            "r_v": r[:, 0], "r_omega": r[:, 1]}
