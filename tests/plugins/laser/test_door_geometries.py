"""detect_doors from beam angles: other lasers (1,081 beams over 270 degrees, 720 over 360),
clockwise scanners and doors across a full circle's seam, against the simulator's ground truth."""

import numpy as np
import pytest

from plugins.laser.door import detect_doors, ground_truth_features, wrap_angle
from plugins.scitos.laser import LaserSpec, scan
from plugins.scitos.world import load_world

LASERS = {
    "lms1xx_270": LaserSpec.from_fov(1081, 270.0, range_max=20.0),
    "ring_360": LaserSpec.from_fov(720, 360.0, range_max=12.0),
    "short_360": LaserSpec.from_fov(720, 360.0, range_max=4.0),
}


def _scans(spec: LaserSpec, scenario: str, region: str, n: int, seed: int, turn: float = 0.0):
    world = load_world(scenario)
    rng = np.random.default_rng(seed)
    poses = world.regions[region].sample(rng, n)
    poses[:, 2] += turn
    return world, poses, np.stack([scan(world.segments, p, spec, rng) for p in poses])


def _errors(f, poses, door):
    d, alpha, beta = ground_truth_features(
        poses[:, 0], poses[:, 1], poses[:, 2], door.centre, door.normal
    )
    return (
        np.median(np.abs(f["d"] - d)),
        np.degrees(np.median(np.abs(wrap_angle(f["alpha"] - alpha)))),
        np.degrees(np.median(np.abs(f["beta"] - beta))),
    )


@pytest.mark.parametrize("name", sorted(LASERS))
@pytest.mark.parametrize("region", ["A", "B"])
def test_other_lasers_meet_the_feature_targets(name, region):
    spec = LASERS[name]
    world, poses, ranges = _scans(spec, "door", region, 120, seed=5)
    f = detect_doors(ranges, spec.angle_min, spec.angle_increment, spec.range_max)
    assert f["detected"].all()
    d_err, alpha_err, beta_err = _errors(f, poses, world.doors[0])
    assert d_err < 0.02 and alpha_err < 1.0 and beta_err < 1.0, (d_err, alpha_err, beta_err)


def test_hokuyo_from_its_field_of_view_is_the_default_laser():
    assert LaserSpec.from_fov(682, 681 * 360 / 1024) == LaserSpec()
    ring = LASERS["ring_360"]
    assert ring.angle_min == pytest.approx(-np.pi + ring.angle_increment / 2, abs=1e-6)
    assert ring.angle_max == pytest.approx(np.pi - ring.angle_increment / 2, abs=1e-6)
    with pytest.raises(ValueError, match="fov_deg"):
        LaserSpec.from_fov(100, 400.0)


def test_a_door_behind_a_full_circle_laser_is_found_across_the_seam():
    spec = LASERS["short_360"]
    # facing away from the door: the opening is behind, where beam 0 meets the last beam
    world, poses, ranges = _scans(spec, "door", "A", 80, seed=9, turn=np.pi)
    f = detect_doors(ranges, spec.angle_min, spec.angle_increment, spec.range_max)
    assert f["detected"].all()
    straddling = f["id1"] < f["id2"]
    assert 0.2 < straddling.mean() < 0.8  # both cases occur, and both are right
    for rows in (straddling, ~straddling):
        part = {k: v[rows] for k, v in f.items()}
        d_err, alpha_err, beta_err = _errors(part, poses[rows], world.doors[0])
        assert d_err < 0.02 and alpha_err < 1.0 and beta_err < 1.0, (d_err, alpha_err, beta_err)


def test_a_clockwise_scanner_gives_the_same_features_with_its_own_indexes():
    spec = LASERS["lms1xx_270"]
    _, _, ranges = _scans(spec, "two_doors", "B", 40, seed=2)
    ccw = detect_doors(ranges, spec.angle_min, spec.angle_increment, spec.range_max)
    last = spec.angle_min + (spec.n_beams - 1) * spec.angle_increment
    cw = detect_doors(ranges[:, ::-1], last, -spec.angle_increment, spec.range_max)
    assert ccw["detected"].all() and cw["detected"].all()
    for key in ("d", "alpha", "beta", "d1", "d2"):
        np.testing.assert_allclose(cw[key], ccw[key], atol=1e-9)
    np.testing.assert_array_equal(cw["id1"], spec.n_beams - 1 - ccw["id1"])
    np.testing.assert_array_equal(cw["id2"], spec.n_beams - 1 - ccw["id2"])


@pytest.mark.parametrize("name", sorted(LASERS))
def test_single_scan_path_matches_the_batch_bit_for_bit_on_other_lasers(name):
    spec = LASERS[name]
    rng = np.random.default_rng(4)
    world = load_world("two_doors")
    scans = [
        scan(world.segments, (rng.uniform(-2, 2), rng.uniform(-3, 2), rng.uniform(-np.pi, np.pi)),
             spec, rng)
        for _ in range(60)
    ]  # fmt: skip
    wall = np.array([[-3.0, 0.0, 3.0, 0.0]])  # and scans without a door: a plain wall
    scans += [scan(wall, (rng.uniform(-1, 1), -1.5, rng.uniform(-np.pi, np.pi)), spec, rng)
              for _ in range(20)]  # fmt: skip
    ranges = np.stack(scans)
    for sign in (1, -1):  # counter-clockwise and clockwise
        r = ranges if sign > 0 else ranges[:, ::-1]
        a0 = spec.angle_min if sign > 0 else spec.angle_max
        batch = detect_doors(r, a0, sign * spec.angle_increment, spec.range_max)
        assert 0.2 < batch["detected"].mean() < 1.0
        for i in range(len(r)):
            one = detect_doors(r[i], a0, sign * spec.angle_increment, spec.range_max)
            for key, value in one.items():
                assert value.shape == () and value.dtype == batch[key].dtype
                assert np.array_equal(value, batch[key][i], equal_nan=True), (i, key)
