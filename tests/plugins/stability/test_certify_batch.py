"""The fast paths against the reference path (``Settings(reference=True)``) on the main job's setups.

The three Lyapunov setups of configs/door_simplified.yaml (the paper's plant and V, with and
without the tolerance, and the exact unicycle with x^T P x) run through both paths: batched
numpy-interval certificates against ball arithmetic box by box, the closed-loop simulation of
all starts at once against one solve_ivp per start, the counterexample search with exact
gradients against finite differences. The tolerances, stated here:

- the selection, statuses, certified values, grid results and regions: equal;
- the box counts of the proofs: within BOX_TOLERANCE (the two enclosures differ in tightness:
  numpy intervals are slightly tighter than python-flint's balls);
- the search's maxima and counterexample points: within SEARCH_TOLERANCE (relative; the
  minimiser's iterates differ with the gradient; a counterexample is confirmed in ball
  arithmetic on both paths);
- the simulations: converged and left_box equal, times and final norms within SIM_TOLERANCE
  (scipy's RK45 steps on both paths; the sums inside a step are ordered differently).
"""

import numpy as np
import pytest
import yaml

from plugins.stability.analysis import Settings, analyse, build_loop, sweep_range
from plugins.stability.certify_batch import certify_many, compile_batch_family
from plugins.stability.grid import Box, Grid
from plugins.stability.intervals import compile_intervals
from plugins.stability.plants import PAPER_CONTROLLER, STATES
from plugins.stability.stages import LyapunovParams

BOX_TOLERANCE = 0.10  # relative difference of box counts allowed between the two enclosures
SEARCH_TOLERANCE = 1e-6  # relative, for search_max_vdot and the counterexample coordinates
SIM_TOLERANCE = 1e-9  # absolute, for time_to_centre (s) and final_norm
_NEAR = {"search_max_vdot": SEARCH_TOLERANCE, "counterexample_d": SEARCH_TOLERANCE,
         "counterexample_alpha": SEARCH_TOLERANCE, "counterexample_beta": SEARCH_TOLERANCE}


def _main_job_setups() -> dict[str, dict]:
    """The stability.lyapunov stages of the main job, read from the config itself."""
    with open("configs/door_simplified.yaml") as fh:
        stages = yaml.safe_load(fh)["stages"]
    return {s["id"]: s["with"] for s in stages if s["uses"] == "stability.lyapunov"}


def _run(with_: dict, reference: bool, values: tuple[float, ...], grid: int):
    p = LyapunovParams(**with_)
    dom = p.domain
    s = Settings(grid=Grid(Box.from_degrees(dom["d"], dom["alpha"], dom["beta"]), grid), sweep_name="K",
                 sweep_values=values, tol=p.tol, select=p.select, search=p.search, certify=p.certify,
                 simulate=p.simulate, sim_per_axis=3, max_boxes=p.max_boxes, reference=reference)
    return analyse(build_loop(p.plant, PAPER_CONTROLLER), p.candidate, s)


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["lyapunov_paper", "lyapunov_paper_tol", "lyapunov_exact"])
def test_batched_certificates_equal_the_reference_on_the_main_jobs_setups(stage):
    with_ = _main_job_setups()[stage]
    # every value of the sweep where the exact setup changes its verdict, and a few beyond
    values = (4.0, 5.5, 6.0, 10.0, 20.0) if stage == "lyapunov_exact" else (5.0, 10.0, 20.0)
    assert set(values) <= set(sweep_range(*with_["sweep"]["K"]))
    new, ref = _run(with_, False, values, 41), _run(with_, True, values, 41)
    assert new.selection == ref.selection
    skip = {"certificate_boxes", *_NEAR}
    for a, b in ((new.sweep, ref.sweep), (new.roa, ref.roa)):
        assert a.columns == b.columns
        for c in a.columns:
            if c not in skip:
                assert a[c].equals(b[c]), (stage, c, a[c].to_list(), b[c].to_list())  # NaN equals NaN here
    for c, rel in _NEAR.items():
        x, y = (np.array(t[c].to_list(), dtype=float) for t in (new.sweep, ref.sweep))  # None -> NaN
        assert np.array_equal(np.isnan(x), np.isnan(y)), (stage, c)
        assert np.allclose(x, y, rtol=rel, atol=rel, equal_nan=True), (stage, c, x, y)
    _same_simulations(new.closed_loop, ref.closed_loop, with_.get("simulate", True))
    nb, rb = np.array(new.sweep["certificate_boxes"]), np.array(ref.sweep["certificate_boxes"])
    assert np.all(np.abs(nb - rb) <= BOX_TOLERANCE * np.maximum(rb, 1)), (nb, rb)
    if stage == "lyapunov_exact":
        status = dict(zip(new.sweep["K"], new.sweep["status"], strict=True))
        assert status[5.5] == "counterexample found" and status[6.0] == "certified"
        assert (nb[np.array(values) >= 6] > 0).all()  # proofs were actually run


def _same_simulations(new, ref, simulated: bool) -> None:
    assert new.columns == ref.columns and new.height == ref.height == (27 if simulated else 0)
    for c in ("d0", "alpha0", "beta0", "K", "converged", "left_box"):
        assert new[c].equals(ref[c]), c
    for c in ("time_to_centre", "final_norm"):
        x, y = (np.array(t[c].to_list(), dtype=float) for t in (new, ref))
        assert np.array_equal(np.isnan(x), np.isnan(y)) and np.allclose(x, y, rtol=0, atol=SIM_TOLERANCE, equal_nan=True), c


def test_a_counterexample_from_the_batch_is_confirmed_in_ball_arithmetic():
    loop = build_loop("unicycle", PAPER_CONTROLLER)
    from plugins.stability.candidates import make_candidate
    from plugins.stability.vdot import derive

    cand = make_candidate("quadratic", loop)  # d^2 + alpha^2 + beta^2: V-dot > 0 somewhere for small K
    vdot = derive(loop, cand).vdot
    fam = compile_batch_family(vdot, cand.expr, loop.params)
    (k,) = loop.params
    (cert,) = certify_many([fam.bind({k: 0.5})], Box().bounds, exclude_radius=0.05)
    assert cert.outcome == "counterexample found"
    import flint

    x = cert.counterexample
    value = fam.g_exact(*[flint.arb(c) for c in x], flint.arb(0.5))[0]
    assert value > 0 and np.linalg.norm(x) >= 0.05


def test_interval_enclosures_contain_every_sampled_value():
    import sympy as sp

    d, a, b = STATES
    e = d**2 * sp.cos(a) - sp.Rational(1, 10) * sp.sin(b) * a**3 / (1 + d) + sp.pi * b**4 - sp.exp(a) * sp.atan(b)
    (fn,) = [compile_intervals([e], STATES)]
    rng = np.random.default_rng(0)
    c = rng.uniform([0, -1.6, -1.6], [4, 1.6, 1.6], size=(5000, 3))
    w = rng.uniform(0, 1, size=(5000, 3)) * rng.choice([1e-9, 1e-3, 1.0], size=(5000, 1))
    lo, hi = np.maximum(c - w, [0, -9, -9]), c + w
    ((elo, ehi),) = fn(*[(lo[:, i], hi[:, i]) for i in range(3)])
    f = sp.lambdify(STATES, e, "numpy")
    for _ in range(10):
        x = lo + rng.uniform(size=lo.shape) * (hi - lo)
        v = f(x[:, 0], x[:, 1], x[:, 2])
        assert np.all((elo <= v) & (v <= ehi))
    assert np.all(ehi - elo >= 0)


def test_functions_numpy_intervals_do_not_enclose_fall_back_to_the_reference_path():
    import sympy as sp

    from plugins.stability.analysis import _families
    from plugins.stability.certify import CheckFamily
    from plugins.stability.intervals import Unsupported

    d, a, b = STATES
    with pytest.raises(Unsupported, match="Max"):
        compile_intervals([sp.Max(d, a)], STATES)
    fam = _families(-d**2 - sp.Max(a, b) ** 2, d**2 + a**2 + b**2, (), reference=False)
    assert isinstance(fam.vdot, CheckFamily)  # ball arithmetic, box by box
