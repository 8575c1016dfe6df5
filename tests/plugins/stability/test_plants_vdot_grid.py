"""Kinematics, V-dot and the grid sweep against independent computations."""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from plugins.stability.candidates import make_candidate
from plugins.stability.grid import Box, Grid, sweep_grid
from plugins.stability.plants import (
    PAPER_CONTROLLER,
    STATES,
    closed_loop,
    derive_unicycle_polar,
    plant_from_spec,
    symbol,
)
from plugins.stability.vdot import compile_separable, derive

K = symbol("K")


def test_unicycle_preset_matches_the_cartesian_derivation():
    derived = derive_unicycle_polar()
    plant = plant_from_spec("unicycle")
    for name, rhs in zip(("d", "alpha", "beta"), plant.rhs, strict=True):
        assert sp.simplify(derived[name] - rhs) == 0, name


def test_paper_preset_drops_only_the_bearing_rotation_term():
    paper, exact = plant_from_spec("paper"), plant_from_spec("unicycle")
    d, alpha, _ = STATES
    diff = [sp.simplify(e - p) for p, e in zip(paper.rhs, exact.rhs, strict=True)]
    assert diff[0] == 0 and diff[2] == 0
    assert sp.simplify(diff[1] - symbol("v") * sp.sin(alpha) / d) == 0


def test_table3_controller_cancels_the_singularity_and_gives_an_equilibrium():
    loop = closed_loop(plant_from_spec("unicycle"), PAPER_CONTROLLER)
    assert loop.params == (K,)
    assert loop.is_equilibrium_at_origin()
    table2 = closed_loop(plant_from_spec("paper"), {"v": "d/40 + 1/10", "omega": "beta/2 - alpha/4"})
    assert not table2.is_equilibrium_at_origin()


@pytest.mark.parametrize("plant", ["paper", "unicycle"])
@pytest.mark.parametrize("cand", ["paper", "quadratic", "linearised"])
def test_vdot_matches_finite_differences_of_v_along_trajectories(plant, cand):
    loop = closed_loop(plant_from_spec(plant), PAPER_CONTROLLER)
    c = make_candidate(cand, loop)
    der = derive(loop, c)
    params = {K: 7.0}
    subs = {**params, **c.values(params)}
    f = sp.lambdify(STATES, [e.subs(subs) for e in loop.f], "numpy")
    v = sp.lambdify(STATES, c.expr.subs(subs), "numpy")
    vdot = sp.lambdify(STATES, der.vdot.subs(subs), "numpy")
    sol = solve_ivp(lambda t, x: f(*x), (0, 5), [2.0, 0.6, -0.4], dense_output=True, rtol=1e-11, atol=1e-12)
    h = 1e-4
    for t in np.linspace(0.5, 4.5, 9):
        fd = (v(*sol.sol(t + h)) - v(*sol.sol(t - h))) / (2 * h)
        assert fd == pytest.approx(vdot(*sol.sol(t)), rel=1e-5, abs=1e-8)


def test_separable_split_equals_direct_evaluation():
    loop = closed_loop(plant_from_spec("unicycle"), PAPER_CONTROLLER)
    c = make_candidate("linearised", loop)
    sep = compile_separable(derive(loop, c).vdot, loop.params, c.aux)
    assert sep.split
    rng = np.random.default_rng(0)
    x = rng.uniform([0, -1.5, -1.5], [4, 1.5, 1.5], size=(500, 3)).T
    values = [{K: k, **c.values({K: k})} for k in (5.0, 11.0)]
    split = sep.evaluate(values, *x)
    direct = np.vstack([sep.direct_fn(*x, *[v[s] for s in sep.symbols]) for v in values])
    np.testing.assert_allclose(split, direct, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_grid_sweep_matches_brute_force_per_point_evaluation():
    loop = closed_loop(plant_from_spec("paper"), PAPER_CONTROLLER)
    c = make_candidate("paper", loop)
    der = derive(loop, c)
    vd, vv = compile_separable(der.vdot, loop.params, ()), compile_separable(c.expr, loop.params, ())
    grid = Grid(Box(), 9)
    ks = [1.0, 10.0]
    res = sweep_grid(vd, vv, [{K: k} for k in ks], grid, tol=1e-12, exclude_radius=0.3, max_points=100)
    ds, al, be = grid.axes()
    for i, k in enumerate(ks):
        expr = der.vdot.subs(K, k)
        vals = []
        for d in ds:
            for a in al:
                for b in be:
                    if d * d + a * a + b * b >= 0.3**2:
                        vals.append((float(expr.subs({STATES[0]: d, STATES[1]: a, STATES[2]: b})), (d, a, b)))
        assert res.points[i] == len(vals)
        assert res.violations[i] == sum(v > 1e-12 for v, _ in vals)
        best = max(vals)
        assert res.max_vdot[i] == pytest.approx(best[0], rel=1e-9)
        # V-dot is even in (alpha, beta), so the worst point is one of a tie: check its value
        at_worst = float(expr.subs(dict(zip(STATES, res.worst[i], strict=True))))
        assert at_worst == pytest.approx(best[0], rel=1e-9)
    assert res.positive_definite.all()
