"""The body of the ``stability.lyapunov`` stage (imported when the stage runs, not at registration)."""

from __future__ import annotations

import polars as pl
import sympy as sp

from pipeline import DataError, Table
from plugins.stability.analysis import Settings, analyse, build_loop, sweep_range
from plugins.stability.grid import Box, Grid
from plugins.stability.plants import STATES, symbol
from plugins.stability.plots import plot_sweep, plot_vdot_slices


def _controller_from_models(tables: list[Table], restructure: str) -> tuple[dict[str, sp.Expr], dict]:
    """v and omega from upstream model tables, the v model restructured as in Table 3."""
    from plugins.narmax.model import models_from_table

    models = {}
    for t in tables:
        models.update(models_from_table(t))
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


def _model_table(controller: dict[str, sp.Expr], name: str, chosen: float | None, models: dict):
    """Table 4: the controller with the chosen value substituted, as a model table."""
    from plugins.narmax.model import Model, models_to_table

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
    return models_to_table(out, meta={"source": "stability.lyapunov", name: chosen})


def run_lyapunov(inputs, params, ctx):
    """Lyapunov check of the closed loop over a parameter sweep, with certificates and the optimised model."""
    tables = inputs.get("models") or []
    models: dict = {}
    if tables:
        controller, models = _controller_from_models(list(tables), params.restructure)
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
