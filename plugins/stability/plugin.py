"""The ``stability.lyapunov`` stage: a thin wrapper over :mod:`plugins.stability.analysis`."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from pipeline import Input, Params, StageSpec, hookimpl
from plugins.stability.presets import PAPER_CONTROLLER, PLANT_PRESETS, SELECT_RULES


class LyapunovParams(Params):
    plant: str | dict[str, str] = Field(
        "paper", description="'paper' (eqs. 2-4), 'unicycle' (exact kinematics) or a mapping state -> equation in v, omega"
    )
    controller: dict[str, str] = Field(
        default_factory=lambda: dict(PAPER_CONTROLLER),
        description="v and omega as expressions in d, alpha, beta and free parameters; used when no model tables are given",
    )
    restructure: Literal["paper", "none"] = Field(
        "paper", description="for upstream models: 'paper' drops the v model's constant and makes its d term d/K (Table 3)"
    )
    candidate: str = Field("paper", description="'paper' (eq. 8), 'quadratic', 'linearised' (x^T P x) or an expression")
    lyapunov_q: tuple[float, float, float] = Field((1.0, 1.0, 1.0), description="diagonal of Q for 'linearised'")
    grid: int = Field(101, ge=3, le=401, description="grid points per axis")
    domain: dict[str, tuple[float, float]] = Field(
        default_factory=lambda: {"d": (0.0, 4.0), "alpha": (-90.0, 90.0), "beta": (-90.0, 90.0)},
        description="box: d in m, alpha and beta in degrees",
    )
    sweep: dict[str, tuple[float, float, float] | dict[str, list[float]]] = Field(
        default_factory=lambda: {"K": (0.5, 20.0, 0.5)},
        description="one parameter: [start, stop, step] (inclusive) or {values: [...]}",
    )
    values: dict[str, float] = Field(default_factory=dict, description="fixed values of other free symbols")
    tol: float = Field(0.0, ge=0, description="a point violates when V-dot > tol (1e-12 ignores round-off)")
    exclude_radius: float = Field(0.0, ge=0, description="leave out points with |(d, alpha, beta)| < radius")
    select: Literal["smallest_pass", "smallest_certified", "largest_pass"] = Field(
        "smallest_pass", description="rule for the chosen value"
    )
    search: bool = Field(True, description="search for counterexamples beyond the grid")
    certify: bool = Field(True, description="interval branch-and-bound certificates")
    simulate: bool = Field(True, description="closed-loop simulation cross-check at the chosen value")
    max_boxes: int = Field(20_000, ge=1, description="branch-and-bound budget per value")
    sim_per_axis: int = Field(4, ge=1, description="simulation starts per axis")
    sim_t_max: float = Field(300.0, gt=0, description="simulation horizon (s)")
    plot: bool = Field(True, description="write the PNG figures")

    @field_validator("plant")
    @classmethod
    def _plant(cls, v):
        if isinstance(v, str) and v not in PLANT_PRESETS:
            raise ValueError(f"unknown plant {v!r}; expected one of {sorted(PLANT_PRESETS)} or a mapping")
        return v

    @field_validator("sweep")
    @classmethod
    def _sweep(cls, v):
        if len(v) != 1:
            raise ValueError(f"sweep exactly one parameter, got {sorted(v)}")
        (spec,) = v.values()
        if isinstance(spec, dict):
            if set(spec) != {"values"} or not spec["values"]:
                raise ValueError("a sweep mapping must be {values: [v1, v2, ...]}")
        else:
            start, stop, step = spec
            if step <= 0 or stop < start:
                raise ValueError(f"sweep range [start, stop, step] needs step > 0 and stop >= start, got {list(spec)}")
        return v

    @field_validator("domain")
    @classmethod
    def _domain(cls, v):
        if set(v) != {"d", "alpha", "beta"}:
            raise ValueError(f"domain needs d, alpha and beta, got {sorted(v)}")
        if v["d"][0] < 0 or any(hi <= lo for lo, hi in v.values()):
            raise ValueError("domain: each [lo, hi] needs hi > lo, and d >= 0")
        return v


def run_lyapunov(inputs, params: LyapunovParams, ctx):
    """Lyapunov check of the closed loop over a parameter sweep, with certificates and the optimised model."""
    from plugins.stability.stage import (
        run_lyapunov as run,  # sympy and scipy load only when it runs
    )

    return run(inputs, params, ctx)


@hookimpl
def pipe_register_stages(register):
    register(
        StageSpec(
            name="stability.lyapunov",
            func=run_lyapunov,
            params=LyapunovParams,
            inputs=(Input("models", optional=True, many=True, doc="model tables with outputs v and omega"),),
            outputs=("sweep", "selection", "model", "derivation", "roa", "closed_loop", "plot"),
            version="1",
            doc="Lyapunov check of the door-traversal closed loop over a K sweep: grid, counterexamples, "
            "certificates, region of attraction, simulation, and the optimised controller (Tables 3-4).",
        )
    )


__all__ = ["LyapunovParams", "SELECT_RULES", "run_lyapunov"]
