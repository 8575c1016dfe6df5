"""detect_doors / ground_truth_features: signs, accuracy against the simulator's ground truth."""

import numpy as np
import pytest

from plugins.laser.door import detect_doors, ground_truth_features
from plugins.scitos.laser import LaserSpec, scan
from plugins.scitos.world import load_world

SPEC = LaserSpec()


def _detect(ranges):
    return detect_doors(ranges, SPEC.angle_min, SPEC.angle_increment, SPEC.range_max)


def test_ground_truth_signs_follow_the_conventions():
    # left of the normal line (x < 0), heading +y: the centre is on the right
    d, alpha, beta = ground_truth_features(-1.0, -1.0, np.pi / 2, (0.0, 0.0), (0.0, 1.0))
    assert d == pytest.approx(np.sqrt(2))
    assert alpha == pytest.approx(np.pi / 4)
    assert beta == pytest.approx(-np.pi / 4)
    # on the normal line facing the centre: all zero but d
    d, alpha, beta = ground_truth_features(0.0, -2.0, np.pi / 2, (0.0, 0.0), (0.0, 1.0))
    assert (d, alpha, beta) == pytest.approx((2.0, 0.0, 0.0))


def test_region_a_scans_match_ground_truth_within_targets():
    world = load_world("door")
    rng = np.random.default_rng(7)
    poses = world.regions["A"].sample(rng, 200)
    scans = np.stack([scan(world.segments, p, SPEC, rng) for p in poses])
    f = _detect(scans)
    door = world.doors[0]
    d, alpha, beta = ground_truth_features(
        poses[:, 0], poses[:, 1], poses[:, 2], door.centre, door.normal
    )
    assert f["detected"].all()
    assert np.median(np.abs(f["d"] - d)) < 0.02
    assert np.degrees(np.median(np.abs(f["alpha"] - alpha))) < 1.0
    assert np.degrees(np.median(np.abs(f["beta"] - beta))) < 1.0
    # jambs: id1 is the left jamb, at a higher beam index than the right jamb id2
    assert (f["id1"] > f["id2"]).all()
    left, right = door.jambs()
    d1 = np.hypot(left[0] - poses[:, 0], left[1] - poses[:, 1])
    d2 = np.hypot(right[0] - poses[:, 0], right[1] - poses[:, 1])
    assert np.median(np.abs(f["d1"] - d1)) < 0.02
    assert np.median(np.abs(f["d2"] - d2)) < 0.02


def test_no_door_in_view_is_flagged_with_nan_not_filled():
    world = load_world("door")
    # behind the door wall, facing away from it: nothing in range
    ranges = np.stack([scan(world.segments, (0.0, 1.0, np.pi / 2), SPEC, None)] * 2)
    f = _detect(ranges)
    assert not f["detected"].any()
    assert np.isnan(f["d"]).all() and np.isnan(f["alpha"]).all() and np.isnan(f["beta"]).all()
    assert (f["id1"] == -1).all() and (f["id2"] == -1).all()


def test_a_plain_wall_is_not_a_door():
    wall = np.array([[-3.0, 0.0, 3.0, 0.0]])
    f = _detect(scan(wall, (0.0, -1.5, np.pi / 2), SPEC, None))
    assert not f["detected"]


def test_the_nearest_door_is_chosen_and_a_passed_door_is_ignored():
    world = load_world("two_doors")
    first, second = world.doors
    before = _detect(scan(world.segments, (0.1, -1.5, 1.6), SPEC, None))
    assert before["d"] == pytest.approx(
        ground_truth_features(0.1, -1.5, 1.6, first.centre, first.normal)[0], abs=0.02
    )
    between = _detect(scan(world.segments, (0.0, 0.4, np.pi / 2), SPEC, None))
    assert between["d"] == pytest.approx(1.6, abs=0.02)


def test_single_scan_gives_scalars():
    world = load_world("door")
    f = _detect(scan(world.segments, (0.3, -2.0, 1.4), SPEC, None))
    assert f["detected"].shape == () and bool(f["detected"])
    d, alpha, beta = ground_truth_features(0.3, -2.0, 1.4, (0.0, 0.0), (0.0, 1.0))
    assert float(f["alpha"]) == pytest.approx(float(alpha), abs=np.radians(0.5))
    assert float(f["beta"]) == pytest.approx(float(beta), abs=np.radians(0.5))


def test_bad_shapes_and_widths_are_rejected():
    with pytest.raises(ValueError, match="shape"):
        _detect(np.ones((2, 3, 4)))
    with pytest.raises(ValueError, match="min_width"):
        detect_doors(
            np.ones((1, 682)),
            SPEC.angle_min,
            SPEC.angle_increment,
            4.0,
            min_width=2.0,
            max_width=1.0,
        )


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"fit_beams": 2, "range_min": 0.02}, {"jump": 0.15, "beyond": 0.3, "max_width": 3.0}],
)
def test_single_scan_path_gives_the_batch_results_bit_for_bit(kwargs):
    # the closed loop calls detect_doors per scan, door.features on batches: same bits
    rng = np.random.default_rng(11)
    scans = []
    for name in ("door", "two_doors"):
        world = load_world(name)
        for region in ("A", "B"):
            for p in world.regions[region].sample(rng, 40):
                scans.append(scan(world.segments, p, SPEC, rng))
        for _ in range(60):  # anywhere, any heading: doors passed, walls only, nothing at all
            p = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi))
            scans.append(scan(world.segments, p, SPEC, rng))
    ranges = np.stack(scans)
    ranges[0, 100:110] = np.nan
    ranges[1, 300] = -1.0
    batch = detect_doors(ranges, SPEC.angle_min, SPEC.angle_increment, SPEC.range_max, **kwargs)
    assert 0.3 < batch["detected"].mean() < 1.0
    for i, r in enumerate(ranges):
        one = detect_doors(r, SPEC.angle_min, SPEC.angle_increment, SPEC.range_max, **kwargs)
        assert one.keys() == batch.keys()
        for key, value in one.items():
            assert value.shape == () and value.dtype == batch[key].dtype
            assert np.array_equal(value, batch[key][i], equal_nan=True), (i, key)
