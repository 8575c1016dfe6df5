"""Model tables from files are data: term names are parsed by the term grammar, never run.

A table whose term is Python code, outside the grammar, of absurd power, or
whose coefficient column is text is an ``InputError`` (a ``DataError`` once
out of the stage) naming the file and the row; nothing is executed.
"""

from __future__ import annotations

import builtins

import numpy as np
import polars as pl
import pytest
import sympy

from pipeline import Table
from plugins.errors import InputError
from plugins.narmax.model import Model, models_from_table
from plugins.narmax.stages import models_to_table


@pytest.fixture
def model_file(tmp_path):
    table = models_to_table([Model(output="v", terms=("1", "d(k)", "y(k-1)^2"), coefficients=[0.1, 0.025, -0.5])])
    path = tmp_path / "model.parquet"
    table.df.write_parquet(path)
    return path, dict(table.meta)


def read_with_term(model_file, row: int, term: str | None) -> Table:
    path, meta = model_file
    df = pl.read_parquet(path)
    terms = df["term"].to_list()
    terms[row] = term
    df.with_columns(pl.Series("term", terms, dtype=pl.String)).write_parquet(path)
    return Table(pl.read_parquet(path), meta, source=str(path))


@pytest.mark.parametrize(("term", "says"), [
    ("__import__('os').system('touch pwned')", "cannot parse term"),
    ("d(k).__class__", "cannot parse term"),
    ("exec('import builtins; builtins.PWNED = 1')", "cannot parse term"),
    ("d(k-1)^1000000000", "power above 100"),
    ("d(k-x)", "cannot parse term"),
    (None, "must both be strings"),
])
def test_a_malformed_term_names_the_file_and_row_and_runs_nothing(model_file, tmp_path, monkeypatch, term, says):
    monkeypatch.chdir(tmp_path)
    table = read_with_term(model_file, 1, term)
    with pytest.raises(InputError, match=says) as info:
        models_from_table(table)
    assert info.value.source == str(model_file[0]) and info.value.where == "row 1"
    assert not (tmp_path / "pwned").exists() and not hasattr(builtins, "PWNED")


def test_text_coefficients_are_refused(model_file):
    path, meta = model_file
    df = pl.read_parquet(path).with_columns(pl.col("coefficient").cast(pl.String))
    with pytest.raises(InputError, match="'coefficient' must be numeric"):
        models_from_table(Table(df, meta, source=str(path)))


def test_a_well_formed_file_round_trips_and_evaluates(model_file):
    path, meta = model_file
    (model,) = models_from_table(Table(pl.read_parquet(path), meta, source=str(path))).values()
    assert model.terms == ("1", "d(k)", "y(k-1)^2")
    assert model.evaluate({("d", 0): 2.0, ("y", 1): 3.0}) == pytest.approx(0.1 + 0.05 - 4.5)
    exact = model.to_sympy(rational=True)
    assert {sympy.Rational(1, 40), sympy.Rational(1, 10), sympy.Rational(-1, 2)} <= exact.atoms(sympy.Rational)
    assert Model(output="v", terms=("1",), coefficients=[np.nan]).to_sympy(rational=True) is sympy.nan
