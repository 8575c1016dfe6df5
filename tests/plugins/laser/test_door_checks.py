"""door.features says when its door is not one door; honours each scan's range_min; door.plot draws."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline import DataError, SimpleContext, Table
from plugins.ingest.stages import IngestMcapParams, ingest_mcap
from plugins.laser.door_checks import door_jumps
from plugins.laser.stages import DoorFeaturesParams, DoorPlotParams, door_features, door_plot
from plugins.scitos.stages import SimulateParams, scitos_simulate


@pytest.fixture(scope="module")
def scans(tmp_path_factory) -> pl.DataFrame:
    tmp: Path = tmp_path_factory.mktemp("door_checks")
    sim = scitos_simulate({}, SimulateParams(episodes=3, region="A", seed=5, plot=False),
                   SimpleContext(files_dir=tmp / "sim"))
    return ingest_mcap({"files": sim["logs"]}, IngestMcapParams(), SimpleContext(scratch_dir=tmp / "i")).df.collect()


def features(df: pl.DataFrame, **params):
    ctx = SimpleContext()
    return door_features({"scans": Table(df, source="scans")}, DoorFeaturesParams(**params), ctx).df, ctx


def test_door_jumps_counts_steps_within_episodes_only():
    d = np.array([1.0, 1.1, 3.0, 3.05, np.nan, 0.2])
    det = np.array([True, True, True, True, False, True])
    ep = pl.Series(["a", "a", "a", "b", "b", "b"])
    assert door_jumps(d, det, ep, 0.5) == (2, 1)  # a: 1.0->1.1, 1.1->3.0 (jump); a->b and via the miss: none


def test_a_tracked_door_does_not_warn_and_shuffled_scans_do(scans):
    _, ctx = features(scans)
    assert ctx.metrics["door_jumps"] == 0 and ctx.metrics["door_steps"] > 50
    assert not any("jumps" in w for w in ctx.warnings)
    # the same scans in random order within each episode, without their pose: the "door" leaps from scan to scan
    rng = np.random.default_rng(0)
    shuffled = scans.with_columns(pl.Series("order", rng.permutation(scans.height))).sort("episode", "order")
    shuffled = shuffled.drop("order", "x", "y", "theta")
    _, ctx = features(shuffled)
    share = ctx.metrics["door_jumps"] / ctx.metrics["door_steps"]
    assert share > 0.1
    (w,) = [w for w in ctx.warnings if "jumps" in w]
    assert w.startswith(f"the detected door jumps by more than 0.5 m between consecutive scans in "
                        f"{ctx.metrics['door_jumps']} of {ctx.metrics['door_steps']} steps")
    _, quiet = features(shuffled, warn_jump_share=0.99)
    assert not any("jumps" in w for w in quiet.warnings)


def test_with_the_pose_a_door_is_one_door_where_it_stays_in_the_world(scans):
    """Issue 31: a robot driving around a room sees "doors" in different walls at similar distances; d does
    not jump, the door's place in the world does. Here the headings of alternate blocks of scans are turned
    by 90 degrees: every scan and its d are unchanged, but the door they see is elsewhere in the world."""
    turned = scans.with_columns(theta=pl.col("theta") + np.pi / 2 * ((pl.int_range(pl.len()) // 5) % 2))
    _, ctx = features(turned)
    (w,) = [w for w in ctx.warnings if "jumps" in w]
    assert "(in the world frame, from the pose)" in w and ctx.metrics["door_jumps"] > 0.1 * ctx.metrics["door_steps"]
    _, blind = features(turned.drop("theta"))  # without a pose: only d, which does not jump
    assert blind.metrics["door_jumps"] == 0 and not any("jumps" in w for w in blind.warnings)
    # scans of one door, shuffled but each with its own pose, stay one door in the world
    rng = np.random.default_rng(0)
    shuffled = scans.with_columns(pl.Series("order", rng.permutation(scans.height))).sort("episode", "order")
    _, kept = features(shuffled.drop("order"))
    assert kept.metrics["door_jumps"] < 0.1 * kept.metrics["door_steps"]


def test_beams_below_the_scans_range_min_are_no_returns(scans):
    assert scans["range_min"].unique().to_list() == [pytest.approx(0.02)]  # the simulator's LaserScan
    base, _ = features(scans)
    row = int(np.flatnonzero(base["detected"].to_numpy())[0])
    i1, i2 = sorted((base["id1"][row], base["id2"][row]))
    r = scans["ranges"].to_numpy().copy()
    r[row, i1 + 2 : i2 - 1] = 0.01  # a driver's too-close readings inside the opening
    broken = scans.with_columns(pl.Series("ranges", r, dtype=scans.schema["ranges"]))
    honoured, _ = features(broken)
    assert honoured["detected"][row] and honoured["d"][row] == pytest.approx(base["d"][row], abs=0.02)
    ignored, _ = features(broken.drop("range_min"))  # without the scan's range_min: a wall at 1 cm
    assert not ignored["detected"][row] or abs(ignored["d"][row] - base["d"][row]) > 0.02


def test_door_plot_draws_scans_and_needs_the_ranges(scans, tmp_path):
    feats, _ = features(scans)
    out = door_plot({"features": Table(feats, source="features")}, DoorPlotParams(scans=4),
                    SimpleContext(files_dir=tmp_path))
    (path,) = out.df["path"].to_list()
    assert Path(path).read_bytes()[:4] == b"\x89PNG" and out.files == ("path",)
    dropped, _ = features(scans, drop_ranges=True)
    with pytest.raises(DataError, match=r"features: no column ranges: door.plot reads door.features' output"):
        door_plot({"features": Table(dropped, source="features")}, DoorPlotParams(), SimpleContext(files_dir=tmp_path))


def test_coarse_code_codes_beams_below_range_min_as_no_return():
    from plugins.laser.stages import CoarseCodeParams, laser_coarse_code

    r = np.full((2, 4), 2.0, dtype=np.float32)
    r[:, 0] = 0.01  # below range_min 0.05: a driver's "too close"
    df = pl.DataFrame({"ranges": pl.Series(r.tolist(), dtype=pl.Array(pl.Float32, 4)),
                       "range_max": [4.0, 4.0], "range_min": [0.05, 0.0]})
    out = laser_coarse_code({"scans": Table(df)}, CoarseCodeParams(sectors=2), SimpleContext()).df
    assert out["u1"].to_list() == pytest.approx([(4.0 + 2.0) / 2, (0.01 + 2.0) / 2])  # no return: range_max
