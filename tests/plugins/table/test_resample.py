"""table.resample: a 40 Hz scans table to 4 Hz, by the stated rules, episode by episode."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline import DataError, SimpleContext, Table
from plugins.table.resample import resample
from plugins.table.stages import ResampleParams, table_resample

T0 = 1_700_000_000.0  # epoch seconds: float t carries ~0.2 us of rounding noise


def scans(n: int = 41, rate: float = 40.0, episode: str = "a", beams: int = 3) -> pl.DataFrame:
    k = np.arange(n)
    ranges = (k[:, None] + np.arange(beams)[None, :] / 10).astype(np.float32)
    return pl.DataFrame(
        {
            "episode": [episode] * n,
            "t": T0 + k / rate,
            "ranges": pl.Series(ranges.tolist(), dtype=pl.Array(pl.Float32, beams)),
            "v": k * 0.1,
            "source": [f"{episode}.bag"] * n,
        }
    )


def test_latest_takes_the_sample_on_each_tick():
    out, stats = resample(scans(), 4.0, "latest")
    assert out.height == 5 and stats.rows_out == 5
    np.testing.assert_allclose(out["t"].to_numpy() - T0, [0, 0.25, 0.5, 0.75, 1.0], atol=1e-6)
    assert out["v"].to_list() == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0])  # samples 0, 10, 20...
    assert out.schema == scans().schema
    assert out["ranges"].to_numpy()[1].tolist() == pytest.approx([10.0, 10.1, 10.2])


def test_mean_over_the_window_ending_at_each_tick():
    out, stats = resample(scans(), 4.0, "mean")
    # window (t_{k-1}, t_k]: samples 1..10 for tick 1, 11..20 for tick 2; tick 0 only sample 0
    assert out["v"].to_list() == pytest.approx([0.0, 0.55, 1.55, 2.55, 3.55])
    assert out["ranges"].to_numpy()[1].tolist() == pytest.approx([5.5, 5.6, 5.7], rel=1e-6)
    assert out.schema["ranges"] == pl.Array(pl.Float32, 3)
    assert out["source"].to_list() == ["a.bag"] * 5 and stats.empty_windows == 0


def test_within_episodes_each_from_its_own_start():
    df = pl.concat([scans(21, episode="a"), scans(11, episode="b").with_columns(pl.col("t") + 7.3)])
    out, stats = resample(df.sample(fraction=1.0, shuffle=True, seed=0), 4.0, "latest")
    assert stats.groups == 2
    assert out.group_by("episode", maintain_order=True).len().sort("episode")["len"].to_list() == [3, 2]
    b = out.filter(pl.col("episode") == "b")
    np.testing.assert_allclose(b["t"].to_numpy() - T0 - 7.3, [0, 0.25], atol=1e-6)


def test_gaps_give_null_rows_under_mean_and_hold_under_latest():
    df = scans(41).filter((pl.col("t") - T0 < 0.26) | (pl.col("t") - T0 > 0.76))
    out, stats = resample(df, 4.0, "mean")
    assert out["v"].to_list()[2:4] == [None, None] and stats.empty_windows == 2
    assert out["ranges"].to_list()[2] is None
    held, _ = resample(df, 4.0, "latest")
    assert held["v"].to_list() == pytest.approx([0.0, 1.0, 1.0, 1.0, 4.0])


def test_nan_is_left_out_of_a_mean_and_inf_kept():
    df = scans(11).with_columns(
        pl.Series("v", [np.nan] + [1.0] * 10), pl.Series("w", [np.inf] + [0.0] * 10)
    )
    out, _ = resample(df, 4.0, "mean")
    assert out["v"].to_list() == [None, 1.0]
    assert out["w"].to_list() == [np.inf, 0.0]


def test_stage_metrics_and_errors(tmp_path):
    ctx = SimpleContext(files_dir=tmp_path / "f", scratch_dir=tmp_path / "s")
    table = table_resample({"table": Table(scans(), meta={"kind": "ingest.scans"})},
                           ResampleParams(rate=4.0, rule="mean"), ctx)
    assert table.df.height == 5 and table.meta["resampled"] == {"rate": 4.0, "rule": "mean"}
    assert ctx.metrics["rows_in"] == 41 and ctx.metrics["rows_out"] == 5
    with pytest.raises(DataError, match="no column 'time'"):
        table_resample({"table": Table(scans())}, ResampleParams(rate=4.0, time="time"), ctx)


def test_t_and_t_ns_both_become_the_ticks():
    df = scans(11).with_columns(t_ns=pl.Series([int(T0 * 1e9) + k * 25_000_000 for k in range(11)]))
    for rule in ("latest", "mean"):
        out, _ = resample(df, 4.0, rule, time="t_ns")
        assert out["t_ns"].to_list() == [int(T0 * 1e9), int(T0 * 1e9) + 250_000_000]
        np.testing.assert_allclose(out["t"].to_numpy() - T0, [0, 0.25], atol=1e-6)


def test_a_time_glitch_and_repeated_times_are_warned_about_with_their_rows(tmp_path):
    """Issue 29 (weak 12): one t = t0 - 5 added 20 rows of the glitched value in silence; repeats said nothing."""
    t = (T0 + np.arange(41) / 40.0).tolist()
    t[7] = T0 - 5.0
    glitched = scans().with_columns(pl.Series("t", t))
    ctx = SimpleContext(files_dir=tmp_path / "f", scratch_dir=tmp_path / "s")
    out = table_resample({"table": Table(glitched)}, ResampleParams(rate=4.0), ctx).df
    assert out.height == 25 and ctx.metrics["unordered"] == 1 and ctx.metrics["duplicates"] == 0
    (warning,) = ctx.warnings
    assert warning.startswith("1 row(s) go back in time (first: row 7 of group 'a': t = 1699999995.0 after ")
    assert "grid starts at its earliest time" in warning
    repeated = scans(11).with_columns(pl.Series("t", [T0 + min(k, 9) / 40.0 for k in range(10)] + [T0 + 9 / 40.0]),
                                      pl.Series("v", [float(k) for k in range(11)]))
    ctx = SimpleContext(files_dir=tmp_path / "f2", scratch_dir=tmp_path / "s2")
    out = table_resample({"table": Table(repeated)}, ResampleParams(rate=40.0), ctx).df
    assert ctx.metrics["duplicates"] == 1 and ctx.metrics["unordered"] == 0
    assert out["v"].to_list()[-1] == 10.0  # latest: the last of the rows at one time, in the input's order
    assert ctx.warnings == [f"1 row(s) repeat an earlier time (first: t = {T0 + 9 / 40.0} of group 'a'); "
                            "rule latest: the last of them in the input's order is used"]
    in_order = SimpleContext(files_dir=tmp_path / "f3", scratch_dir=tmp_path / "s3")
    table_resample({"table": Table(scans())}, ResampleParams(rate=4.0), in_order)
    assert in_order.warnings == [] and in_order.metrics["unordered"] == 0
