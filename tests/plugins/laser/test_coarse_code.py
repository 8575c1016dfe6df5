"""coarse_code and the laser.coarse_code stage: sector averages of consecutive beams, u1 the rightmost."""

import numpy as np
import polars as pl
import pytest

from pipeline import DataError, SimpleContext, Table
from plugins.laser.coarse import coarse_code
from plugins.laser.stages import CoarseCodeParams, coarse_code_stage


def test_sectors_average_62_consecutive_beams_rightmost_first():
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.1, 3.9, size=(5, 682))
    u = coarse_code(ranges)
    assert u.shape == (5, 11)
    for k in range(11):
        np.testing.assert_allclose(u[:, k], ranges[:, 62 * k : 62 * (k + 1)].mean(axis=1))


def test_a_near_obstacle_on_the_right_lowers_u1_only():
    ranges = np.full((1, 682), 3.0)
    ranges[0, :62] = 0.5  # beam 0 is the rightmost
    u = coarse_code(ranges)[0]
    assert u[0] == pytest.approx(0.5)
    np.testing.assert_allclose(u[1:], 3.0)


def test_no_return_and_nan_count_as_range_max():
    ranges = np.full((2, 682), 2.0)
    ranges[0, :31] = np.inf
    ranges[1, 62:93] = np.nan
    ranges[1, 93:124] = 9.0  # beyond range_max: clipped
    u = coarse_code(ranges, range_max=4.0)
    assert u[0, 0] == pytest.approx(3.0)
    assert u[1, 1] == pytest.approx(4.0)
    assert np.isfinite(u).all()


def test_configurable_sector_count_and_single_scan():
    ranges = np.arange(682, dtype=np.float64) / 1000
    u = coarse_code(ranges, sectors=2)
    assert u.shape == (2,)
    assert u[0] == pytest.approx(ranges[:341].mean())


def test_indivisible_beam_count_is_an_error():
    with pytest.raises(ValueError, match="682 beams cannot be split into 10"):
        coarse_code(np.ones((1, 682)), sectors=10)
    with pytest.raises(ValueError, match="sectors must be a positive"):
        coarse_code(np.ones((1, 682)), sectors=0)


# -- the laser.coarse_code stage ------------------------------------------------------------


def _scans(ranges: np.ndarray, range_max=4.0) -> Table:
    n, beams = ranges.shape
    return Table(
        pl.DataFrame(
            {
                "episode": ["e"] * n,
                "ranges": pl.Series(ranges.astype(np.float32), dtype=pl.Array(pl.Float32, beams)),
                "range_max": np.broadcast_to(np.asarray(range_max, dtype=np.float64), (n,)).copy(),
                "v": np.arange(n, dtype=np.float64),
            }
        ),
        source="ingest.scans",
    )


def test_stage_adds_u1_to_u11_to_the_rows():
    rng = np.random.default_rng(1)
    ranges = rng.uniform(0.2, 3.8, size=(7, 682))
    ranges[0, :5] = np.inf
    ctx = SimpleContext()
    out = coarse_code_stage({"scans": _scans(ranges)}, CoarseCodeParams(chunk_rows=3), ctx).df
    assert out.columns == ["episode", "ranges", "range_max", "v", *[f"u{k}" for k in range(1, 12)]]
    expected = coarse_code(ranges.astype(np.float32), 11, 4.0)
    np.testing.assert_allclose(
        out.select(f"u{k}" for k in range(1, 12)).to_numpy(), expected, rtol=1e-6
    )
    assert ctx.metrics["scans"] == 7


def test_stage_uses_each_rows_range_max_and_a_configurable_sector_count():
    ranges = np.full((2, 682), np.inf)
    params = CoarseCodeParams(sectors=2, prefix="s", drop_ranges=True)
    out = coarse_code_stage(
        {"scans": _scans(ranges, range_max=[4.0, 5.6])}, params, SimpleContext()
    ).df
    assert "ranges" not in out.columns
    assert out["s1"].to_list() == [4.0, pytest.approx(5.6)] and out["s2"][1] == pytest.approx(5.6)


def test_stage_rejects_an_indivisible_beam_count_naming_the_input():
    with pytest.raises(
        DataError, match=r"ingest.scans, column 'ranges': 682 beams cannot be split into 4"
    ):
        coarse_code_stage(
            {"scans": _scans(np.ones((2, 682)))}, CoarseCodeParams(sectors=4), SimpleContext()
        )
    with pytest.raises(DataError, match="no 'ranges' column"):
        coarse_code_stage(
            {"scans": Table(pl.DataFrame({"x": [1]}))}, CoarseCodeParams(), SimpleContext()
        )
