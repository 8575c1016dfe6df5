"""Issue 33: the default held-out choice (repeated time blocks, paired with the one-step choice)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest
from pydantic import ValidationError

from pipeline import DataError, SimpleContext, Table
from plugins.errors import InputError
from plugins.narmax.model import Model
from plugins.narmax.selection import choice, repeated_held_out
from plugins.narmax.selection.choice import Candidate
from plugins.narmax.selection.held_out import make_folds
from plugins.narmax.selection.repeated_held_out import PairedHeldOut, Scored, paired, paired_pick
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors

DC_MOTOR = Path(__file__).resolve().parents[4] / "bench" / "data" / "dc_motor.parquet"
SISO = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}


def narx(n: int, seed: int) -> pl.DataFrame:
    """y = 0.5 y(k-1) + u(k-1) + 0.3 u(k-1)^2 - 0.2 y(k-2) + w, white input and noise."""
    rng = np.random.default_rng(seed)
    u, w, y = rng.uniform(-1, 1, n), rng.normal(0, 0.02, n), np.zeros(n)
    for k in range(2, n):
        y[k] = 0.5 * y[k - 1] + u[k - 1] + 0.3 * u[k - 1] ** 2 - 0.2 * y[k - 2] + w[k]
    return pl.DataFrame({"u": u, "y": y})


def regressors(df: pl.DataFrame, spec: dict = SISO) -> Table:
    return narmax_regressors({"data": Table(df)}, RegressorsParams(**spec), SimpleContext())


def ope(regs: Table, **params):
    ctx = SimpleContext()
    out = narmax_ope({"regressors": regs}, OpeParams(**params), ctx)
    return Model.from_table(out["model"]), out, ctx


def test_shifted_blocks_move_every_boundary_and_keep_each_fold_whole():
    df = regressors(narx(400, 0)).df
    plain, _ = make_folds(df, 4, "blocks", 2)
    shifted, piece = make_folds(df, 4, "blocks", 2, shift=0.5)
    assert np.array_equal(np.bincount(plain.row_fold), np.bincount(shifted.row_fold))  # same fold sizes
    assert not np.array_equal(plain.row_fold, shifted.row_fold)
    # the rows before the first shifted boundary and after the last are the last fold: two pieces of it
    assert shifted.row_fold[0] == shifted.row_fold[-1] == 3
    assert piece[0] != piece[-1]
    # a fold's fit never uses the rows whose lags read it (the first 2 rows after each of its blocks)
    starts = np.flatnonzero(np.diff(shifted.row_fold) != 0) + 1
    for s in starts:
        before = shifted.row_fold[s - 1]
        assert not shifted.fit_rows[before][s:s + 2].any()


def test_paired_standard_error_is_the_corrected_resampled_one():
    c, a = np.array([1.0, 2.0, 3.0, 4.0]), np.zeros(4)
    mean, se, n = paired(c, a, folds=5)
    assert (mean, n) == (2.5, 4)
    assert se == pytest.approx(np.std(c, ddof=1) * np.sqrt(1 / 4 + 1 / 4))
    assert paired(np.array([np.nan, 1.0, 2.0]), np.array([0.0, 0.0, np.nan]), 5)[2] == 1  # common units only


def test_the_anchor_stays_unless_a_candidate_beats_it_clearly():
    def scored(size, units):
        return Scored(Candidate("one_step", {"y": [f"t{i}" for i in range(size)]}), np.array(units, float))

    anchor = scored(30, [1.0, 1.1, 0.9, 1.0, 1.0])
    smaller_as_good = scored(15, [1.0, 1.0, 1.0, 1.05, 0.95])  # the loss: within noise, fewer terms
    noisy_gain = scored(20, [0.5, 1.5, 0.6, 1.4, 0.9])  # a lower mean, but not clearly
    assert paired_pick([anchor, smaller_as_good, noisy_gain], anchor, 1.0, 0.01, 5) is anchor
    clear = scored(25, [0.8, 0.9, 0.7, 0.8, 0.8])
    assert paired_pick([anchor, smaller_as_good, clear], anchor, 1.0, 0.01, 5) is clear


@pytest.mark.slow
def test_default_keeps_the_one_step_model_on_the_short_dc_motor_record():
    """The issue-21 choice (3 folds, one-standard-error rule to fewer terms) traded BIC's 30 terms for fewer that
    simulate worse on this 500-sample record; the default keeps the one-step model and says why."""
    df = pl.read_parquet(DC_MOTOR).filter(pl.col("part") == "train").select("u", "y")
    spec = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": 5, "output_lags": 5}
    regs = regressors(df, {**spec, "input_lags": list(range(1, 6))})
    gens = ["one_step", "pruned"]
    one, _, _ = ope(regs, selection="one_step")
    old, _, _ = ope(regs, selection={"method": "held_out", "generators": gens})
    new, out, ctx = ope(regs, selection={"method": "held_out_paired", "generators": gens})
    assert len(old.terms) < len(one.terms)  # what the issue measured
    assert new.terms == one.terms
    np.testing.assert_allclose(new.coefficients, one.coefficients, rtol=1e-9)
    assert new.meta["selection"] == "held_out_paired"
    assert new.meta["held_out_folds"] == 5 and new.meta["held_out_repeats"] == 2 and new.meta["held_out_units"] == 10
    assert "no candidate beat the one-step choice" in new.meta["held_out_reason"]
    assert ctx.metrics["held_out.generator"] == "one_step"


def test_default_takes_a_clearly_better_candidate_and_records_the_gain():
    """On an output-error system least squares biases the one-step model; refined coefficients simulate better."""
    rng = np.random.default_rng(3)
    n = 800
    u, x = rng.uniform(-1, 1, n), np.zeros(n)
    for k in range(1, n):
        x[k] = 0.9 * x[k - 1] + 0.5 * u[k - 1]
    df = pl.DataFrame({"u": u, "y": x + rng.normal(0, 0.3, n)})
    regs = regressors(df, {"inputs": ["u"], "output": "y", "degree": 1, "input_lags": [1], "output_lags": 1})
    m, _, _ = ope(regs, selection={"method": "held_out_paired", "generators": ["one_step", "refined"]})
    assert m.meta["held_out_generator"] == "refined"
    assert m.meta["held_out_gain"] > m.meta["held_out_gain_se"] > 0
    np.testing.assert_allclose(m.coefficient("y(k-1)"), 0.9, atol=0.05)


def test_a_refinement_that_diverges_falls_back_to_least_squares_with_a_warning(monkeypatch):
    regs = regressors(narx(600, 1))

    def diverging(models, seg, **kw):
        return {o: m.replace(coefficients=np.full(len(m.terms), 3.0), std_errors=None)
                for o, m in models.items()}

    monkeypatch.setattr(choice, "refine_by_shooting", diverging)
    monkeypatch.setattr(repeated_held_out, "paired_pick", lambda scored, *a: scored[-1])  # the refined candidate
    m, _, ctx = ope(regs, selection={"method": "held_out_paired", "generators": ["one_step", "refined"]})
    assert any("refined coefficients diverge" in w for w in ctx.warnings)
    assert m.meta["held_out_generator"] == "refined"
    assert np.all(np.abs(m.coefficients) < 2)  # least squares, not the diverging set
    assert np.all(np.isfinite(m.std_errors))


def test_bad_settings_are_config_errors_that_say_what_to_change():
    regs = regressors(narx(120, 2))
    with pytest.raises(DataError, match=r"lower folds \(at most"):
        ope(regs, selection={"method": "held_out_paired", "folds": 30})
    with pytest.raises(ValidationError, match="only apply to selection held_out_paired"):
        OpeParams(selection="one_step", repeats=2)  # the flat spelling of issue 33
    with pytest.raises(ValidationError, match="one_step"):
        OpeParams(selection={"method": "one_step", "repeats": 2})
    with pytest.raises(InputError, match="folds must be >= 2"):
        PairedHeldOut(folds=1)
    short = regressors(narx(14, 2))
    with pytest.raises(DataError, match="lower folds"):
        ope(short, selection={"method": "held_out_paired", "folds": 3})  # asked for: an error


def test_the_default_on_a_record_too_short_for_its_split_is_the_one_step_model_with_a_warning():
    short = regressors(narx(14, 2))
    m, _, ctx = ope(short)
    one, _, _ = ope(short, selection="one_step")
    assert m.terms == one.terms
    assert m.meta["held_out_generator"] == "one_step"
    assert any("held-out choice skipped" in w and "selection: one_step" in w for w in ctx.warnings)
