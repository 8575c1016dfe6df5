"""TSQR over a stored table read slice by slice equals TSQR over the table in memory, bit for bit."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline.errors import DataError
from plugins.errors import InputError
from plugins.narmax.basis.regressors import CandidateSpec, build_regressors
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.estimation.tsqr_scan import lazy_r_factor
from plugins.narmax.selection.outputs import select_from_table
from plugins.narmax.types import Rules


@pytest.fixture
def stored(tmp_path):
    """A NARX system's candidate table (3 episodes) written with small row groups, and its terms."""
    rng = np.random.default_rng(4)
    rows = []
    for ep in range(3):
        u = rng.normal(size=400)
        y = np.zeros(400)
        for k in range(1, 400):
            y[k] = 0.5 * y[k - 1] + 0.8 * u[k - 1] - 0.3 * u[k - 1] ** 2 + 0.01 * rng.normal()
        rows.append(pl.DataFrame({"episode": f"e{ep}", "u": u, "y": y}))
    spec = CandidateSpec.build(["u"], ["y"], 2, 2, 2, True)
    rm = build_regressors(pl.concat(rows), spec, episode="episode")
    path = tmp_path / "regressors.parquet"
    rm.df.write_parquet(path, row_group_size=97)
    return path, rm


def test_lazy_r_factor_is_the_in_memory_r_factor(stored):
    path, rm = stored
    columns = [*rm.candidates, "y"]
    eager = r_factor(rm.df, columns, chunk_rows=150)
    lazy = lazy_r_factor(pl.scan_parquet(path), rm.df.height, columns, 150)
    assert np.array_equal(eager, lazy)


def test_identify_from_a_scan_selects_the_same_model(stored):
    path, rm = stored
    rules = Rules(criterion="n_terms", n_terms=3)
    eager = select_from_table(rm.df, rm.candidates, ["y"], rules, chunk_rows=150, algorithm="tsqr")[0]
    lazy = select_from_table(pl.scan_parquet(path), rm.candidates, ["y"], rules, chunk_rows=150, algorithm="tsqr")[0]
    assert lazy.terms == eager.terms
    assert set(lazy.terms) == {"y(k-1)", "u(k-1)", "u(k-1)^2"}
    assert np.array_equal(lazy.coefficients, eager.coefficients)


def test_a_bad_value_in_a_slice_names_its_row(stored, tmp_path):
    path, rm = stored
    bad = rm.df.with_columns(pl.when(pl.int_range(pl.len()) == 777).then(float("nan")).otherwise(pl.col("y"))
                             .alias("y"))
    bad.write_parquet(tmp_path / "bad.parquet", row_group_size=97)
    with pytest.raises((InputError, DataError), match="row 777"):
        lazy_r_factor(pl.scan_parquet(tmp_path / "bad.parquet"), bad.height, [*rm.candidates, "y"], 150)
