"""The whole check for one closed loop and candidate: sweep, statuses, selection, ROA, simulation.

Plain numpy/polars; :mod:`plugins.stability.stages` adapts it as the
``stability.lyapunov`` stage. Status of each swept value:

- "counterexample found": a point of the domain (outside the exclusion ball)
  where V-dot > tol holds in ball arithmetic (from the grid's worst point, the
  counterexample search, the near-origin direction or the branch-and-bound);
- "certified": branch-and-bound proved V-dot < 0 (and, for V not a quadratic
  form, V > 0) on the box minus the exclusion ball and the origin;
- "sampled only": no counterexample found, nothing proved.

A value passes when V is positive definite on the grid, no grid point
violates and no counterexample was found.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import polars as pl
import sympy as sp

from plugins.errors import InputError
from plugins.stability.arbfn import compile_arb
from plugins.stability.candidates import Candidate, make_candidate
from plugins.stability.certify import (
    Certificate,
    CheckFamily,
    certify_negative,
    compile_family,
    sylvester_positive,
)
from plugins.stability.certify_batch import (
    BatchFamily,
    certify_many,
    compile_batch_family,
)
from plugins.stability.closed_loop import simulate_batch, simulate_starts, start_grid
from plugins.stability.derivatives import derivatives, hessian_matrix
from plugins.stability.findings import reading_text
from plugins.stability.grid import Grid, SweepResult, recount, sweep_grid
from plugins.stability.intervals import Unsupported
from plugins.stability.plants import STATES, ClosedLoop, closed_loop, plant_from_spec, symbol
from plugins.stability.roa import estimate_roa
from plugins.stability.search import confirm, near_origin, search
from plugins.stability.vdot import Derivation, compile_separable, derive


@dataclass(frozen=True)
class Settings:
    """Everything the check needs besides the closed loop."""

    grid: Grid
    sweep_name: str
    sweep_values: tuple[float, ...]
    fixed: Mapping[str, float] = field(default_factory=dict)
    tol: float = 0.0
    exclude_radius: float = 0.0
    select: str = "smallest_pass"
    search: bool = True
    certify: bool = True
    simulate: bool = True
    max_boxes: int = 20_000
    q_diag: tuple[float, float, float] = (1.0, 1.0, 1.0)
    sim_per_axis: int = 4
    sim_t_max: float = 300.0
    sim_radius: float = 0.05
    # the reference path: certify box by box in ball arithmetic, not in batches; one solve_ivp per
    # simulation start; the counterexample search with finite-difference gradients
    reference: bool = False


@dataclass
class Analysis:
    """The results, as tables, plus what the plots need."""

    loop: ClosedLoop
    candidate: Candidate
    derivation: Derivation
    sweep: pl.DataFrame
    selection: dict
    roa: pl.DataFrame
    closed_loop: pl.DataFrame
    values: list[dict]
    vdot_fn: object  # Separable
    chosen: float | None


_MEMO: dict[tuple, object] = {}  # the symbolic work of the last few analyses, by what determines it
_MEMO_SIZE = 16


def _memo(key: tuple, build: Callable[[], object]) -> object:
    """``build()``, or its result for the same key earlier in this process.

    The main job analyses the same closed loop and candidate twice (the paper's plant with and
    without a tolerance; the exact unicycle over a sweep and at K = 10); the symbolic derivation
    and the compiled functions depend only on the key, so the second stage reuses them (and the
    paper's second sweep, which differs only in tol, its grid pass: :func:`_sweep`). Every
    cached object is immutable in use; a race between two threads only computes a value twice.
    """
    if key in _MEMO:
        return _MEMO[key]
    value = build()
    if len(_MEMO) >= _MEMO_SIZE:
        _MEMO.pop(next(iter(_MEMO)))
    _MEMO[key] = value
    return value


def build_loop(plant: str | Mapping[str, str], controller: Mapping[str, sp.Expr | str]) -> ClosedLoop:
    """Plant + controller -> closed loop; raises InputError when the origin is not an equilibrium."""
    key = ("loop", plant if isinstance(plant, str) else tuple(sorted(plant.items())),
           tuple(sorted((k, v) for k, v in controller.items())))
    return _memo(key, lambda: _build_loop(plant, controller))  # type: ignore[return-value]


def _build_loop(plant: str | Mapping[str, str], controller: Mapping[str, sp.Expr | str]) -> ClosedLoop:
    loop = closed_loop(plant_from_spec(plant), controller)
    if not loop.is_equilibrium_at_origin():
        at0 = ", ".join(f"{s.name}' = {e}" for s, e in zip(STATES, loop.at_origin(), strict=True))
        raise InputError(
            f"the closed loop has no equilibrium at d = alpha = beta = 0 ({at0}); a v model with a "
            "constant term keeps the robot moving there: restructure it (restructure: paper, v = d/K)"
        )
    return loop


def analyse(loop: ClosedLoop, candidate_spec: str, s: Settings, progress=lambda it: it) -> Analysis:
    """Run the sweep, statuses, selection, ROA estimate and simulation for one closed loop."""
    name = symbol(s.sweep_name)
    fixed = {symbol(k): float(v) for k, v in s.fixed.items()}
    missing = set(loop.params) - {name, *fixed}
    if missing:
        raise InputError(f"free symbols {sorted(m.name for m in missing)} need values (sweep or values)")
    key = ("compiled", loop.plant, loop.f, loop.params, candidate_spec, tuple(s.q_diag), s.reference)
    cand, der, vd_sep, v_sep, hess_fn, fam = _memo(key, lambda: _compile(loop, candidate_spec, s))  # type: ignore[misc]
    params = tuple(loop.params)
    values = []
    for k in s.sweep_values:
        p = {**fixed, name: float(k)}
        values.append({**p, **cand.values(p)})
    res = _sweep(key, vd_sep, v_sep, values, s)
    bounds = s.grid.box.bounds
    rows = []
    for i, val in enumerate(progress(values)):
        rows.append(_judge(i, val, res, cand, params, hess_fn, bounds, s, fam))
    _certify_rows(rows, values, fam, cand, bounds, s)  # every value that needs a proof, in one batch
    sweep = pl.DataFrame(rows).with_columns(pl.col(s.sweep_name).cast(pl.Float64))
    chosen = _select(sweep, s.sweep_name, s.select)
    chosen_row = sweep.filter(pl.col(s.sweep_name) == chosen).row(0, named=True) if chosen is not None else None
    roa = _roa(key, vd_sep, v_sep, values, fam, s, sweep, res)
    sim = _simulate(loop, values, s, chosen)
    selection = {
        "parameter": s.sweep_name,
        "chosen": chosen,
        "rule": s.select,
        "status": chosen_row["status"] if chosen_row else "none passes",
        "plant": loop.plant,
        "candidate": cand.name if cand.name != "expression" else candidate_spec,
        "tol": s.tol,
        "exclude_radius": s.exclude_radius,
        "reading": reading_text(sweep, s.sweep_name, s.tol, s.exclude_radius, loop.plant, cand.name, chosen),
    }
    return Analysis(loop, cand, der, sweep, selection, roa, sim, values, vd_sep, chosen)


def _grid_key(compiled: tuple, values: list[dict], s: Settings) -> tuple:
    """What a grid pass depends on besides ``tol``: the compiled functions, the values, grid and radius."""
    return (compiled, tuple(tuple(sorted((k.name, v) for k, v in val.items())) for val in values), s.grid,
            s.exclude_radius)


def _sweep(compiled: tuple, vd_sep, v_sep, values: list[dict], s: Settings) -> SweepResult:
    """:func:`sweep_grid`, or the same values' earlier pass with the violations recounted at this ``tol``.

    The main job checks the paper's plant with and without a tolerance on the same sweep: the
    second stage counts V-dot > tol again, only for the values whose maximum exceeds it.
    """
    key = ("sweep", *_grid_key(compiled, values, s))
    tol, res = _memo(key, lambda: (s.tol, sweep_grid(vd_sep, v_sep, values, s.grid, s.tol, s.exclude_radius)))  # type: ignore[misc]
    return res if tol == s.tol else recount(res, vd_sep, values, s.grid, s.tol, s.exclude_radius)


def _compile(loop: ClosedLoop, candidate_spec: str, s: Settings) -> tuple:
    """The candidate, V-dot and every compiled function of one analysis (no parameter values yet)."""
    cand = make_candidate(candidate_spec, loop, s.q_diag)
    der = derive(loop, cand)
    params = tuple(loop.params)
    vd_sep = compile_separable(der.vdot, params, cand.aux)
    v_sep = compile_separable(cand.expr, params, cand.aux)
    hess0 = hessian_matrix(der.vdot, dict.fromkeys(STATES, 0))  # = sp.hessian(...).subs(x = 0)
    hess_fn = sp.lambdify((*params, *cand.aux), hess0, "numpy")
    fam = _families(der.vdot, cand.expr, (*params, *cand.aux), s.reference)
    return cand, der, vd_sep, v_sep, hess_fn, fam


@dataclass(frozen=True)
class _Families:
    """Everything compiled once per analysis, bound to each swept value.

    ``vdot`` and ``minus_v`` are the certificates' compiled functions, for
    ``certify``: numpy intervals over batches of boxes, or (the reference path,
    or an expression numpy intervals do not enclose) ball arithmetic box by box.
    """

    vdot_arb: object
    vdot: CheckFamily | BatchFamily
    minus_v: CheckFamily | BatchFamily
    vdot_math: object
    vdot_grad_math: object  # None on the reference path (the search differences)
    certify: Callable[..., list[Certificate]]  # (checks, bounds, exclude_radius, levels, max_boxes, tol=)
    symbols: tuple = ()

    def arb_vdot(self, args: list):
        import flint

        balls = [flint.arb(float(a)) for a in args]
        return lambda *x: self.vdot_arb(*x, *balls)


def _families(vdot: sp.Expr, v: sp.Expr, syms: tuple, reference: bool) -> _Families:
    arb = compile_arb([vdot], (*STATES, *syms))
    math_fn = sp.lambdify((*STATES, *syms), vdot, "math")
    grad_fn = None if reference else sp.lambdify((*STATES, *syms), list(derivatives(vdot)[0]), "math", cse=True)
    if not reference:
        try:
            return _Families(arb, compile_batch_family(vdot, v, syms), compile_batch_family(-v, None, syms),
                             math_fn, grad_fn, certify_many, syms)
        except Unsupported:
            pass
    return _Families(arb, compile_family(vdot, v, syms), compile_family(-v, None, syms), math_fn, grad_fn,
                     _certify_one_by_one, syms)


def _certify_one_by_one(checks, bounds, exclude_radius=0.0, levels=None, max_boxes=20_000, tol=0.0):
    """The reference path: :func:`certify_negative` on each check in turn (ball arithmetic, depth first)."""
    levels = levels if levels is not None else [None] * len(checks)
    return [certify_negative(c, bounds, exclude_radius, lv, max_boxes, tol=tol)
            for c, lv in zip(checks, levels, strict=True)]


def _judge(i, val, res, cand, params, hess_fn, bounds, s: Settings, fam: _Families) -> dict:
    subs = {sym: val[sym] for sym in (*params, *cand.aux)}
    args = [subs[p] for p in (*params, *cand.aux)]
    arb_vdot = fam.arb_vdot(args)
    pd_grid = bool(res.positive_definite[i])
    cx, how, reason, boxes = None, "", "", 0
    worst = res.worst[i]
    if res.violations[i] > 0 and (c := confirm(arb_vdot, worst, s.tol)):
        cx, how = c, "grid"
    h = np.asarray(hess_fn(*[subs[p] for p in (*params, *cand.aux)]), dtype=float)
    local, near = near_origin(h, arb_vdot, bounds, s.tol)
    if cx is None and s.exclude_radius <= 0 and near is not None:
        cx, how = near, "near origin"
    search_max = np.nan
    if cx is None and s.search:
        def f(d, a, b):
            return fam.vdot_math(d, a, b, *args)

        grad = (lambda d, a, b: fam.vdot_grad_math(d, a, b, *args)) if fam.vdot_grad_math else None
        search_max, _, c = search(f, arb_vdot, bounds, [worst] if np.isfinite(worst).all() else [], s.tol,
                                  s.exclude_radius, grad=grad)
        if c is not None:
            cx, how = c, "search"
    status = "counterexample found" if cx is not None else "sampled only"
    if cx is None and s.certify and pd_grid:
        status = "to certify"  # by _certify_rows, with the other values
    elif cx is None and not pd_grid:
        reason = "V is not positive definite on the grid"
    row = {
        s.sweep_name: float(val[symbol(s.sweep_name)]),
        "points": int(res.points[i]),
        "violations": int(res.violations[i]),
        "fraction": float(res.fraction[i]),
        "max_vdot": float(res.max_vdot[i]),
        "worst_d": float(worst[0]),
        "worst_alpha": float(worst[1]),
        "worst_beta": float(worst[2]),
        "status": status,
        "positive_definite": pd_grid,
        "near_origin": local,
        "search_max_vdot": float(search_max),
        "counterexample_by": how,
        "counterexample_d": cx.x[0] if cx else None,
        "counterexample_alpha": cx.x[1] if cx else None,
        "counterexample_beta": cx.x[2] if cx else None,
        "certificate_boxes": boxes,
        "reason": reason,
    }
    return row


def _certify_rows(rows: list[dict], values: list[dict], fam: _Families, cand, bounds, s: Settings) -> None:
    """Branch-and-bound on V-dot for every row marked "to certify", then on -V (or Sylvester on P)."""
    todo = [i for i, r in enumerate(rows) if r["status"] == "to certify"]
    subs = {i: {sym: values[i][sym] for sym in fam.symbols} for i in todo}
    certs = fam.certify([fam.vdot.bind(subs[i]) for i in todo], bounds, s.exclude_radius, None, s.max_boxes, tol=s.tol)
    positive = []
    for i, cert in zip(todo, certs, strict=True):
        row = rows[i]
        row["certificate_boxes"] = cert.boxes
        if cert.outcome == "counterexample found":
            x = cert.counterexample
            row.update(status="counterexample found", counterexample_by="branch-and-bound", counterexample_d=x[0],
                       counterexample_alpha=x[1], counterexample_beta=x[2])
        elif cert.outcome != "certified":
            row.update(status="sampled only", reason=f"V-dot: {cert.reason}")
        elif cand.name == "linearised":
            p = [[subs[i][symbol(f"P_{min(a, b)}{max(a, b)}")] for b in range(3)] for a in range(3)]
            pd = sylvester_positive(p)
            row.update(status="certified" if pd else "sampled only",
                       reason="" if pd else "P is not positive definite (Sylvester)")
        else:
            positive.append(i)
    vcerts = fam.certify([fam.minus_v.bind(subs[i]) for i in positive], bounds, s.exclude_radius, None, s.max_boxes)
    for i, vcert in zip(positive, vcerts, strict=True):
        pd = vcert.outcome == "certified"
        rows[i]["certificate_boxes"] += vcert.boxes
        rows[i].update(status="certified" if pd else "sampled only",
                       reason="" if pd else f"V > 0 not proved: {vcert.reason or vcert.outcome}")
    for row in rows:
        row["passes"] = bool(row["positive_definite"] and row["violations"] == 0
                             and row["status"] != "counterexample found")


def _select(sweep: pl.DataFrame, name: str, rule: str) -> float | None:
    if rule == "smallest_certified":
        ok = sweep.filter(pl.col("status") == "certified")
    else:
        ok = sweep.filter(pl.col("passes"))
    if ok.height == 0:
        return None
    return float(ok[name].max() if rule == "largest_pass" else ok[name].min())


def _roa(key, vd_sep, v_sep, values, fam: _Families, s: Settings, sweep: pl.DataFrame, res) -> pl.DataFrame:
    """Grid estimate of c* per value; certified on {V <= 0.99 c*} when the box is not already certified.

    The estimate depends on the grid pass alone (not on ``tol``): memoised with it.
    """
    est = _memo(("roa", *_grid_key(key, values, s)), lambda: estimate_roa(vd_sep, v_sep, values, s.grid, first_pass=res))
    todo = [
        i for i in range(len(values))
        if sweep["status"][i] != "certified" and s.certify and sweep["positive_definite"][i]
        and sweep["near_origin"][i] == "negative definite" and np.isfinite(est.level[i]) and est.level[i] > 0
    ]
    certs = fam.certify([fam.vdot.bind(values[i]) for i in todo], s.grid.box.bounds, 0.0,
                        [0.99 * float(est.level[i]) for i in todo], s.max_boxes)
    outcome = {i: c.outcome for i, c in zip(todo, certs, strict=True)}
    rows = []
    for i, val in enumerate(values):
        level = float(est.level[i])
        if sweep["status"][i] == "certified":
            status = "certified"  # V-dot < 0 on the whole box, so on every sublevel set inside it
        else:
            status = {"certified": "certified", "counterexample found": "counterexample found"}.get(
                outcome.get(i, ""), "sampled only")
        rows.append(
            {
                s.sweep_name: float(val[symbol(s.sweep_name)]),
                "level": level,
                "limited_by": est.limited_by[i],
                "share": float(est.share[i]),
                "certified_level": 0.99 * level if status == "certified" else None,
                "status": status,
            }
        )
    return pl.DataFrame(rows, schema_overrides={"certified_level": pl.Float64})


def _simulate(loop: ClosedLoop, values, s: Settings, chosen: float | None) -> pl.DataFrame:
    schema = {s.sweep_name: pl.Float64, "d0": pl.Float64, "alpha0": pl.Float64, "beta0": pl.Float64,
              "converged": pl.Boolean, "time_to_centre": pl.Float64, "left_box": pl.Boolean, "final_norm": pl.Float64}  # fmt: skip
    if not s.simulate:
        return pl.DataFrame(schema=schema)
    name = symbol(s.sweep_name)
    pick = chosen if chosen is not None else max(s.sweep_values)
    val = next(v for v in values if v[name] == pick)
    closed = [e.xreplace({p: val[p] for p in loop.params}) for e in loop.f]
    starts = start_grid(s.grid.box.bounds, s.sim_per_axis)
    if s.reference:  # one solve_ivp per start
        df = simulate_starts(sp.lambdify(STATES, closed, "math"), starts, s.grid.box.bounds, s.sim_t_max, s.sim_radius)
    else:  # every start at once, the same RK45 steps
        df = simulate_batch(sp.lambdify(STATES, closed, "numpy"), starts, s.grid.box.bounds, s.sim_t_max, s.sim_radius)
    return df.with_columns(pl.lit(float(pick)).alias(s.sweep_name)).select(list(schema))


def sweep_range(start: float, stop: float, step: float) -> tuple[float, ...]:
    """Inclusive range ``start, start+step, ..., <= stop`` (rounded to 12 digits)."""
    n = int(np.floor((stop - start) / step + 1e-9)) + 1
    return tuple(round(start + i * step, 12) for i in range(n))
