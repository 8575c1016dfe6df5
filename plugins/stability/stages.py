"""The ``stability.lyapunov`` stage: parameters, and the adapter around :mod:`plugins.stability.analysis`.

sympy, scipy and matplotlib load when the stage runs, not when the plugin
registers, so a warm rerun of a pipeline never imports them.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import polars as pl
from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from pipeline import DataError, Params, Table, data_errors
from plugins.errors import InputError
from plugins.narmax.model import Model, models_from_table, models_to_frame
from plugins.stability.formulas import formula_problems, free_name_problems
from plugins.stability.presets import PAPER_CONTROLLER, PLANT_PRESETS

#: Most values one sweep may hold. Measured on the shared 2-core machine, the exact unicycle with
#: the linearised candidate at grid 101, without certificates, search or simulation: 10 values
#: 5.5 s and 211 MB, 200 values 11 s and 386 MB (about 0.9 MB per value); each value also gets
#: its certificate (up to max_boxes boxes) and its search. The main job sweeps 40. 1,000 values
#: are about a gigabyte and minutes; the issue's 1e10 would be a MemoryError.
MAX_SWEEP_VALUES = 1_000


def _first_bad(values: list[float]) -> float:
    return next(x for x in values if not math.isfinite(x))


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
            if not all(math.isfinite(x) for x in spec["values"]):
                raise ValueError(f"sweep values must be finite numbers, got {_first_bad(spec['values'])}")
            count = len(spec["values"])
        else:
            start, stop, step = spec
            if not all(math.isfinite(x) for x in spec):
                raise ValueError(f"sweep range [start, stop, step] must be finite numbers, got {list(spec)}")
            if step <= 0 or stop < start:
                raise ValueError(f"sweep range [start, stop, step] needs step > 0 and stop >= start, got {list(spec)}")
            count = math.floor((stop - start) / step + 1e-9) + 1  # as analysis.sweep_range counts
        if count > MAX_SWEEP_VALUES:
            raise ValueError(f"the sweep has {count:,} values, more than {MAX_SWEEP_VALUES:,}: each value costs a "
                             "pass over the grid (about 1 MB of memory at grid 101) and its own certificate; "
                             "use a coarser step or several stages")
        return v

    @field_validator("domain")
    @classmethod
    def _domain(cls, v):
        if set(v) != {"d", "alpha", "beta"}:
            raise ValueError(f"domain needs d, alpha and beta, got {sorted(v)}")
        if v["d"][0] < 0 or any(hi <= lo for lo, hi in v.values()):
            raise ValueError("domain: each [lo, hi] needs hi > lo, and d >= 0")
        return v

    @model_validator(mode="after")
    def _formulas(self):
        """Parse every formula with the names it may use; each problem positioned at its field."""
        free = {**{k: ("sweep", k) for k in self.sweep}, **{k: ("values", k) for k in self.values}}
        problems = free_name_problems(free) + formula_problems(
            self.plant, self.controller, self.candidate, free,
            controller_names="controller" in self.model_fields_set)
        if problems:
            raise ValidationError.from_exception_data(type(self).__name__, [
                InitErrorDetails(type=PydanticCustomError("expression", "{reason}", {"reason": msg}),
                                 loc=loc, input=_excerpt(text))
                for loc, msg, text in problems])
        return self


def _excerpt(text: str, width: int = 80) -> str:
    """The formula for the "got ..." of a config error: its start, never a 10,000-character payload whole."""
    return text if len(text) <= width else f"{text[:width]}... ({len(text):,} characters)"


def _check_sizes(plant: str | dict[str, str], controller: dict[str, Any], candidate: str, free: list[str]) -> None:
    """Upstream models as the controller: bound V-dot's expansion before sympy builds it (DataError)."""
    import sympy as sp

    from plugins.expressions import Size, parse
    from plugins.stability.formulas import size_problem, vdot_size
    from plugins.stability.plants import STATES

    sizes = {}
    for key, expr in controller.items():
        poly = sp.Poly(expr, *STATES)  # a static polynomial model; K (restructured) sits in the coefficients
        params = {s.name for s in expr.free_symbols} - {s.name for s in STATES}
        sizes[key] = Size(poly.total_degree() + len(params), len(poly.terms()), len(poly.terms()),
                          frozenset({s.name for s in STATES} | params))
    equations = PLANT_PRESETS[plant] if isinstance(plant, str) else plant
    cand = candidate if candidate in ("paper", "quadratic", "linearised") else parse(candidate)
    vdot, loop, _ = vdot_size({k: parse(t) for k, t in equations.items()}, sizes, cand, free)
    problem = size_problem(vdot, loop, "the upstream models")
    if problem:
        raise DataError(problem, source="models")


def _controller_from_models(tables: list[Table], restructure: str) -> tuple[dict[str, Any], dict]:
    """v and omega from upstream model tables, the v model restructured as in Table 3."""
    from plugins.stability.plants import symbol

    models = {}
    for t in tables:
        models.update({o: m.process() for o, m in models_from_table(t).items()})  # NARMAX: the process part
    for need in ("v", "omega"):
        if need not in models:
            raise DataError(f"no model for {need!r} among the inputs (outputs: {sorted(models)})", source="models")
    for m in models.values():
        if m.max_lag > 0:
            raise DataError(
                f"model {m.output!r} has lagged terms; the continuous-time analysis needs a static controller",
                source="models",
            )
    if restructure == "paper":
        v = models["v"]
        if v.coefficient("d(k)", default=0.0) == 0.0:
            raise DataError("restructure 'paper' needs a d(k) term in the v model", source="models")
        models["v"] = v.without_terms("1").without_terms("d(k)")
    expr = {k: models[k].to_sympy(rational=True) for k in ("v", "omega")}
    if restructure == "paper":
        expr["v"] = expr["v"] + symbol("d") / symbol("K")
    return expr, models


def _model_table(controller: dict[str, Any], name: str, chosen: float | None, models: dict):
    """Table 4: the controller with the chosen value substituted, as a model table."""
    import sympy as sp

    from plugins.stability.plants import STATES, symbol

    out = []
    for key in ("v", "omega"):
        e = sp.expand(controller[key].subs(symbol(name), chosen)) if chosen is not None else None
        if e is None or e.free_symbols - set(STATES):
            continue
        poly = sp.Poly(e, *STATES)
        terms, coefs = [], []
        for powers, c in poly.terms():
            factors = [f"{s.name}(k)" + (f"^{p}" if p > 1 else "") for s, p in zip(STATES, powers, strict=True) if p]
            terms.append("*".join(factors) or "1")
            coefs.append(float(c))
        base = models.get(key)
        out.append(Model(output=key, terms=tuple(terms), coefficients=coefs, meta=dict(base.meta) if base else {}))
    return Table(*models_to_frame(out, meta={"source": "stability.lyapunov", name: chosen}))


@data_errors(InputError)
def stability_lyapunov(inputs, params: LyapunovParams, ctx):
    """Lyapunov check of the closed loop over a parameter sweep, with certificates and the optimised model."""
    import sympy as sp

    from plugins.stability.analysis import Settings, analyse, build_loop, sweep_range
    from plugins.stability.grid import Box, Grid
    from plugins.stability.plots import plot_sweep, plot_vdot_slices

    tables = inputs.get("models") or []
    models: dict = {}
    if tables:
        controller, models = _controller_from_models(list(tables), params.restructure)
        _check_sizes(params.plant, controller, params.candidate, [*params.sweep, *params.values])
    else:
        controller = dict(params.controller)
    (name, spec), = params.sweep.items()
    values = tuple(float(x) for x in spec["values"]) if isinstance(spec, dict) else sweep_range(*spec)
    dom = params.domain
    s = Settings(
        grid=Grid(Box.from_degrees(dom["d"], dom["alpha"], dom["beta"]), params.grid),
        sweep_name=name,
        sweep_values=values,
        fixed=params.values,
        tol=params.tol,
        exclude_radius=params.exclude_radius,
        select=params.select,
        search=params.search,
        certify=params.certify,
        simulate=params.simulate,
        max_boxes=params.max_boxes,
        q_diag=params.lyapunov_q,
        sim_per_axis=params.sim_per_axis,
        sim_t_max=params.sim_t_max,
    )
    try:
        loop = build_loop(params.plant, controller)
        an = analyse(loop, params.candidate, s, progress=lambda it: ctx.progress(it, total=len(values), desc="K sweep"))
    except ValueError as exc:
        raise DataError(str(exc), source="models" if tables else "controller") from exc
    ctx.metric("chosen", an.chosen)
    ctx.metric("certified", int((an.sweep["status"] == "certified").sum()))
    ctx.metric("counterexamples", int((an.sweep["status"] == "counterexample found").sum()))
    if an.chosen is None:
        ctx.warn(f"no value of {name} passes; the model output is empty. {an.selection['reading']}")
    derivation = pl.DataFrame(an.derivation.rows() + [
        {"quantity": "A = df/dx(0)", "expression": str(loop.jacobian_at_origin()), "latex": sp.latex(loop.jacobian_at_origin())},
        {"quantity": "reading", "expression": an.selection["reading"], "latex": ""},
    ])
    plots = []
    if params.plot:
        show = an.chosen if an.chosen is not None else values[-1]
        val = an.values[values.index(show)]
        sep = an.vdot_fn
        slices = ctx.files_dir / "vdot_slices.png"
        plot_vdot_slices(
            lambda d, a, b: sep.evaluate([val], d, a, b)[0], s.grid.box.bounds,
            [0.5, 2.0, float(dom["d"][1])], f"dV/dt, {loop.plant} plant, {an.selection['candidate']} V, {name} = {show:g}", slices,
        )
        sweep_png = plot_sweep(an.sweep, name, an.chosen, params.tol, ctx.files_dir / "sweep.png")
        plots = [{"figure": "vdot_slices", "path": str(slices)}, {"figure": "sweep", "path": str(sweep_png)}]
    plot_df = pl.DataFrame(plots, schema={"figure": pl.String, "path": pl.String})
    meta = {"kind": "stability.sweep", "parameter": name}
    return {
        "sweep": Table(an.sweep, meta),
        "selection": Table(pl.DataFrame([an.selection]), {"kind": "stability.selection"}),
        "model": _model_table(dict(loop.controller), name, an.chosen, models),
        "derivation": Table(derivation, {"kind": "stability.derivation"}),
        "roa": Table(an.roa, {"kind": "stability.roa"}),
        "closed_loop": Table(an.closed_loop, {"kind": "stability.closed_loop"}),
        "plot": Table(plot_df, {"kind": "stability.plots"}, files=("path",)),
    }
