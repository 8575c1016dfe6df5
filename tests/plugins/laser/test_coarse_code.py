"""coarse_code: sector averages of consecutive beams, u1 the rightmost."""

import numpy as np
import pytest

from plugins.laser.coarse import coarse_code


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
