"""A second sweep of the same values at another tol (recount) against a fresh sweep, bit for bit."""

import dataclasses

import numpy as np
import pytest

from plugins.stability import analysis
from plugins.stability.analysis import Settings, analyse, build_loop
from plugins.stability.candidates import make_candidate
from plugins.stability.grid import Box, Grid, recount, sweep_grid
from plugins.stability.plants import PAPER_CONTROLLER, closed_loop, plant_from_spec, symbol
from plugins.stability.vdot import compile_separable, derive

K = symbol("K")


def _same(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert (x is None and y is None) or np.asarray(x).tobytes() == np.asarray(y).tobytes(), f.name


@pytest.mark.parametrize("radius", [0.0, 0.3])
def test_recount_at_another_tol_is_a_fresh_sweep(radius):
    loop = closed_loop(plant_from_spec("paper"), PAPER_CONTROLLER)
    c = make_candidate("paper", loop)
    vd, vv = compile_separable(derive(loop, c).vdot, loop.params, ()), compile_separable(c.expr, loop.params, ())
    grid, values = Grid(Box(), 11), [{K: k} for k in (0.5, 2.0, 10.0, 20.0)]
    first = sweep_grid(vd, vv, values, grid, tol=0.0, exclude_radius=radius, max_points=300)
    for tol in (0.0, 1e-3, 0.01, 0.5, -1e-3):
        fresh = sweep_grid(vd, vv, values, grid, tol=tol, exclude_radius=radius, max_points=300)
        _same(recount(first, vd, values, grid, tol, radius, max_points=300), fresh)
    assert fresh.violations.sum() > first.violations.sum()  # tol < 0 counts more: the recount did count


def test_a_second_stage_at_another_tol_matches_a_fresh_process():
    loop = build_loop("paper", dict(PAPER_CONTROLLER))
    s = Settings(grid=Grid(Box(), 11), sweep_name="K", sweep_values=(0.5, 2.0, 10.0, 20.0), search=False,
                 certify=False, simulate=False)
    analysis._MEMO.clear()
    fresh = analyse(loop, "paper", dataclasses.replace(s, tol=0.01))
    analysis._MEMO.clear()
    analyse(loop, "paper", s)  # tol = 0 first, as in the main job
    again = analyse(loop, "paper", dataclasses.replace(s, tol=0.01))  # from the memo, recounted
    assert again.sweep.equals(fresh.sweep) and again.roa.equals(fresh.roa)
    assert again.sweep["violations"].to_list() != analyse(loop, "paper", s).sweep["violations"].to_list()
