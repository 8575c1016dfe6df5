"""table.join: the right table's latest row at or before each left row, within episodes."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline import DataError, SimpleContext, Table
from plugins.table.join import asof_join
from plugins.table.stages import JoinParams, table_join

T0 = 1_700_000_000.0  # epoch seconds as floats: ~0.2 us of noise


def scans() -> pl.DataFrame:  # 10 Hz scans in two episodes
    k = np.arange(5)
    return pl.DataFrame({"episode": ["a"] * 5 + ["b"] * 5, "t": np.r_[T0 + k / 10, T0 + 5 + k / 10],
                         "r": np.arange(10.0)})


def imu() -> pl.DataFrame:  # 40 Hz in episode a only from 0.2 s on; b from its start
    k = np.arange(40)
    return pl.DataFrame({"episode": ["a"] * 20 + ["b"] * 20,
                         "t": np.r_[T0 + 0.2 + k[:20] / 40, T0 + 5 + k[:20] / 40],
                         "ax": np.arange(40.0)})


def test_latest_at_or_before_within_the_episode():
    out, stats = asof_join(scans(), imu())
    assert out.columns == ["episode", "t", "r", "ax"] and out.height == 10
    # episode a: scans at 0, .1 have no IMU sample yet; .2 is stamped exactly on sample 0
    assert out["ax"].to_list()[:5] == [None, None, 0.0, 4.0, 8.0]
    # episode b never takes a's samples, though a's last one (t0 + 0.675) is older than b's rows
    assert out["ax"].to_list()[5:] == [20.0, 24.0, 28.0, 32.0, 36.0]
    assert stats.unmatched == 2 and stats.groups_without_right == []


def test_tolerance_nulls_stale_rows_and_order_is_kept():
    left = scans().reverse()
    right = imu().filter(pl.col("ax") < 22)  # b's samples stop at t0 + 5.025
    out, stats = asof_join(left, right, tolerance=0.05)
    assert out["r"].to_list() == list(np.arange(10.0)[::-1])  # the left table's order
    got = dict(zip(out["r"].to_list(), out["ax"].to_list(), strict=True))
    assert got[5.0] == 20.0 and got[6.0] is None  # 0.075 s old: beyond 0.05 s
    assert stats.unmatched == 6


def test_stage_warns_of_episodes_named_differently_and_counts():
    right = imu().with_columns(pl.col("episode").replace({"a": "a#0"}))
    ctx = SimpleContext()
    out = table_join({"left": Table(scans(), source="scans"), "right": Table(right, source="imu")},
                     JoinParams(tolerance=0.1), ctx)
    assert out.df["ax"].to_list()[:5] == [None] * 5
    assert ctx.metrics["rows_unmatched"] == 5
    assert any("1 episode value(s) of the left table have no rows in the right one (a)" in w
               for w in ctx.warnings)


def test_a_column_of_both_tables_comes_in_with_the_suffix():
    right = imu().with_columns(r=pl.lit(1.0))
    out = table_join({"left": Table(scans(), source="scans"), "right": Table(right, source="imu")},
                     JoinParams(), SimpleContext()).df
    assert out["r"].to_list() == scans()["r"].to_list()  # the left's own column, unchanged
    assert set(out["r_right"].drop_nulls().to_list()) == {1.0}
    out = table_join({"left": Table(scans(), source="scans"), "right": Table(right, source="imu")},
                     JoinParams(columns=["r"], suffix="_imu"), SimpleContext()).df
    assert "r_imu" in out.columns and "ax" not in out.columns


def test_a_suffixed_name_the_left_has_and_a_missing_column_are_errors_naming_both_tables():
    right = imu().with_columns(r=pl.lit(1.0))
    left = scans().with_columns(r_right=pl.lit(0.0))
    with pytest.raises(DataError, match=r"scans join imu.*'r_right' is in both tables even with the suffix"):
        table_join({"left": Table(left, source="scans"), "right": Table(right, source="imu")},
                   JoinParams(), SimpleContext())
    with pytest.raises(DataError, match="right table has no column 'gz'"):
        table_join({"left": Table(scans(), source="scans"), "right": Table(imu(), source="imu")},
                   JoinParams(columns=["gz"]), SimpleContext())
