"""Ray casting against analytic distances; kinematics against the closed-form arc; scenarios."""

import numpy as np
import pytest

from plugins.scitos.laser import LaserSpec, cast_rays, scan
from plugins.scitos.robot import RobotSpec, arc, clearance, step
from plugins.scitos.world import ScenarioError, load_world

SPEC = LaserSpec()


def test_laser_geometry_follows_rep117():
    assert SPEC.angles.size == 682
    assert SPEC.angle_max == pytest.approx(-SPEC.angle_min)
    assert SPEC.angle_max == pytest.approx(SPEC.angle_min + 681 * SPEC.angle_increment)
    assert np.degrees(SPEC.angle_max - SPEC.angle_min) == pytest.approx(239.4, abs=0.1)


def test_rays_hit_a_wall_at_the_analytic_distance():
    wall = np.array([[-10.0, 1.5, 10.0, 1.5]])  # y = 1.5, robot at origin facing +y
    r = cast_rays(wall, 0.0, 0.0, np.pi / 2, SPEC.angles)
    front = np.abs(SPEC.angles) < np.radians(80)
    np.testing.assert_allclose(r[front], 1.5 / np.cos(SPEC.angles[front]), rtol=1e-12)
    assert np.isinf(r[np.abs(SPEC.angles) > np.radians(90)]).all()  # looking away from the wall


def test_nearest_of_several_segments_and_segment_ends():
    segs = np.array(
        [[1.0, -0.5, 1.0, 0.5], [2.0, -5.0, 2.0, 5.0]]
    )  # short near wall before a long one
    r = cast_rays(segs, 0.0, 0.0, 0.0, SPEC.angles)
    a = SPEC.angles
    near = np.abs(np.tan(a)) < 0.5 - 1e-9
    far = (np.abs(np.tan(a)) > 0.5 + 1e-9) & (np.abs(np.tan(a)) * 2 < 5) & (np.abs(a) < np.pi / 2)
    np.testing.assert_allclose(r[near], 1.0 / np.cos(a[near]))
    np.testing.assert_allclose(r[far], 2.0 / np.cos(a[far]))


def test_scan_marks_out_of_range_as_inf_and_adds_seeded_noise():
    wall = np.array([[-10.0, 3.0, 10.0, 3.0]])
    clean = scan(wall, (0.0, 0.0, np.pi / 2), LaserSpec(noise=0.0), None)
    assert np.isinf(clean[np.abs(SPEC.angles) > np.arccos(3.0 / 4.0) + 1e-3]).all()
    a = scan(wall, (0.0, 0.0, np.pi / 2), SPEC, np.random.default_rng(1))
    b = scan(wall, (0.0, 0.0, np.pi / 2), SPEC, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    finite = np.isfinite(clean)
    assert np.std(a[finite] - clean[finite]) == pytest.approx(0.01, rel=0.2)
    assert (a[finite] <= SPEC.range_max).all()


def test_arc_matches_the_closed_form_circle():
    x, y, th = arc(1.0, 2.0, 0.3, 0.4, 0.8, 2.0)
    r = 0.4 / 0.8  # turning radius, centre to the left of the heading
    cx, cy = 1.0 - r * np.sin(0.3), 2.0 + r * np.cos(0.3)
    assert x == pytest.approx(cx + r * np.sin(0.3 + 1.6))
    assert y == pytest.approx(cy - r * np.cos(0.3 + 1.6))
    assert th == pytest.approx(1.9)
    xs, ys, _ = arc(0.0, 0.0, 0.5, 0.3, 0.0, 2.0)  # omega = 0: a straight line
    assert (xs, ys) == pytest.approx((0.6 * np.cos(0.5), 0.6 * np.sin(0.5)))


def test_step_without_active_limits_is_the_exact_arc():
    spec = RobotSpec(accel_max=1e9, alpha_max=1e9)
    poses, vel = step((1.0, 2.0, 0.3), (0.4, 0.8), (0.4, 0.8), 2.0, spec, substeps=7)
    assert tuple(poses[-1]) == pytest.approx(arc(1.0, 2.0, 0.3, 0.4, 0.8, 2.0))
    assert vel == pytest.approx((0.4, 0.8))


def test_acceleration_limits_ramp_the_velocity():
    spec = RobotSpec(accel_max=0.5)
    poses, (v, w) = step((0.0, 0.0, 0.0), (0.0, 0.0), (0.5, 0.0), 0.25, spec, substeps=5)
    assert v == pytest.approx(0.125)
    # distance under a ramp of 5 piecewise-constant sub-steps: sum of (i * a h) * h
    h = 0.05
    assert poses[-1, 0] == pytest.approx(sum(i * 0.5 * h * h for i in range(1, 6)))


def test_clearance_to_segments():
    segs = np.array([[0.0, 0.0, 1.0, 0.0]])
    np.testing.assert_allclose(
        clearance(segs, np.array([0.5, 2.0]), np.array([0.3, 0.0])), [0.3, 1.0]
    )


def test_scenarios_load_and_door_width_overrides():
    world = load_world("door")
    assert len(world.doors) == 1 and world.doors[0].width == 1.0
    assert world.segments.shape == (2, 4)
    left, right = world.doors[0].jambs()
    assert tuple(left) == pytest.approx((-0.5, 0.0)) and tuple(right) == pytest.approx((0.5, 0.0))
    two = load_world("two_doors")
    assert [d.width for d in two.doors] == [0.70, 0.80]
    assert load_world("door", door_width=0.8).doors[0].width == 0.8
    assert [d.width for d in load_world("two_doors", [0.9, 1.0]).doors] == [0.9, 1.0]


def test_bad_scenarios_are_reported_with_their_source(tmp_path):
    with pytest.raises(ScenarioError, match="built-in scenarios are door, two_doors"):
        load_world("nope")
    bad = tmp_path / "bad.yaml"
    bad.write_text("doors:\n  - centre: [0, 0]\n    normal: [0, 0]\n    width: 1\n")
    with pytest.raises(ScenarioError, match=r"bad.yaml: doors\[0\].normal must not be zero"):
        load_world(str(bad))
