"""Every YAML snippet of docs/own-logs.md and the README runs as written (issue 31 item 4).

The rule that places each snippet:

- a list of stages (``- id: ...``) of own-logs.md joins the example config of its path, a stage of
  the same id replaced by the snippet's: Path A's on ``configs/examples/own_robot.yaml``, Path B's
  (those of its section) on ``configs/examples/robot_response.yaml``; the file names the guide uses for the
  reader's own bag (``my.bag``) and the committed training bag stand for one generated bag: the
  committed ``train.bag`` with an IMU topic added, so the guide's ``table.join`` of the scans with
  an IMU table meets real data;
- a simulator snippet (``scitos.simulate``, or a ``with:`` of its parameters) is validated and
  planned, not run (it is the simulator's documentation, its runs are tested in tests/plugins/scitos);
- a whole config (``name:`` and ``stages:``) of the README is loaded and planned, less its
  ``plugins:`` line when that names the reader's own files; the tutorial's is run by test_readme.py.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer

from pipeline.config import load_pipeline, pipeline_from_dict
from pipeline.plugins import PluginManager
from pipeline.runner import Runner

ROOT = Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "own-logs.md"
README = ROOT / "README.md"
BAGS = ROOT / "tests" / "data" / "own_robot"
EXAMPLES = ROOT / "configs" / "examples"
BLOCK = re.compile(r"^( *)```yaml\n(.*?)^\1```", re.S | re.M)


def snippets(path: Path) -> list[tuple[int, str]]:
    """``(line, text)`` of every fenced YAML block of ``path``, dedented."""
    text = path.read_text()
    found = []
    for m in BLOCK.finditer(text):
        indent = len(m.group(1))
        body = "\n".join(line[indent:] for line in m.group(2).splitlines())
        found.append((text[: m.start()].count("\n") + 1, body))
    return found


def with_imu(src: Path, dst: Path) -> Path:
    """``src`` (a ROS 1 bag) with ``/imu/data`` (sensor_msgs/Imu) stamped at each laser scan."""
    from tests.data.own_robot.make_bag import _typestore

    ts = _typestore(True)
    T = ts.types
    with AnyReader([src]) as reader, Writer(dst) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=ts) for c in reader.connections}
        imu = writer.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts)
        for conn, ns, raw in reader.messages():
            writer.write(conns[conn.topic], ns, raw)
            if conn.topic == "/front_laser/scan":
                v3 = T["geometry_msgs/msg/Vector3"]
                stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
                msg = T["sensor_msgs/msg/Imu"](
                    header=T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="imu"),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=np.zeros(9), angular_velocity=v3(x=0.0, y=0.0, z=np.sin(ns / 1e9)),
                    angular_velocity_covariance=np.zeros(9), linear_acceleration=v3(x=0.0, y=0.0, z=9.81),
                    linear_acceleration_covariance=np.zeros(9))
                writer.write(imu, ns, ts.serialize_ros1(msg, "sensor_msgs/msg/Imu"))
    return dst


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """A copy of the layout the examples expect, its training bag replaced by one with an IMU."""
    root = tmp_path_factory.mktemp("snippets")
    (root / "pyproject.toml").touch()
    shutil.copytree(BAGS, root / "tests" / "data" / "own_robot",
                    ignore=shutil.ignore_patterns("*.py", "train.bag", "__pycache__"))
    with_imu(BAGS / "train.bag", root / "tests" / "data" / "own_robot" / "train.bag")
    return root


def path_b_lines() -> range:
    """The guide's lines of Path B: from its section heading to the next one."""
    lines = GUIDE.read_text().splitlines()
    start = next(i for i, line in enumerate(lines, 1) if line.startswith("## ") and "Path B" in line)
    end = next((i for i, line in enumerate(lines, 1) if i > start and line.startswith("## ")), len(lines) + 1)
    return range(start, end)


def guide_stage_lists() -> tuple[list[dict], list[dict], list[str]]:
    """The guide's stage snippets of Path A and of Path B, and its simulator ``with:`` snippets."""
    path_a, path_b, simulator = [], [], []
    in_b = path_b_lines()
    for line, text in snippets(GUIDE):
        doc = yaml.safe_load(text)
        if isinstance(doc, dict) and set(doc) == {"with"}:
            simulator.append(text)
            continue
        assert isinstance(doc, list), f"docs/own-logs.md:{line}: neither stages nor a `with:`"
        for stage in doc:
            if stage["uses"] == "scitos.simulate":
                simulator.append(yaml.safe_dump({"with": stage.get("with", {})}))
            else:
                (path_b if line in in_b else path_a).append(stage)
    return path_a, path_b, simulator


def merged(example: Path, stages: list[dict]) -> dict:
    """The example config with each of ``stages`` in place of its stage of the same id (or added)."""
    doc = yaml.safe_load(example.read_text())
    ids = [s["id"] for s in doc["stages"]]
    for stage in stages:
        stage = yaml.safe_load(yaml.safe_dump(stage).replace("my.bag", "tests/data/own_robot/train.bag"))
        if stage["id"] in ids:
            doc["stages"][ids.index(stage["id"])] = stage
        else:
            doc["stages"].append(stage)
    return doc


def run(doc: dict, project: Path, monkeypatch) -> tuple[dict, Runner]:
    monkeypatch.chdir(project)  # the examples name their bags from the repository root
    pm = PluginManager(load_entry_points=False)
    pipeline = pipeline_from_dict(doc, pm, base_dir=project)
    summary = Runner(pipeline, pm).run()
    return summary, Runner(pipeline, pm)


def test_the_snippets_are_found():
    path_a, path_b, simulator = guide_stage_lists()
    assert {s["uses"] for s in path_a} >= {"ingest.rosbag", "ingest.topics", "table.join", "table.resample",
                                           "door.features", "narmax.regressors", "narmax.ope", "narmax.validate"}
    assert [s["id"] for s in path_b][:1] == ["log"] and "narmax.analyze" in {s["uses"] for s in path_b}
    assert len(simulator) == 2
    assert len(snippets(README)) >= 2


@pytest.mark.slow
def test_path_a_snippets_run_on_a_bag_with_an_imu(project, monkeypatch):
    path_a, _, _ = guide_stage_lists()
    summary, runner = run(merged(EXAMPLES / "own_robot.yaml", path_a), project, monkeypatch)
    by_id = {s["id"]: s for s in summary["stages"]}
    assert {by_id[s]["status"] for s in ("scans_imu", "validate", "design")} == {"run"}
    assert not by_id["scans_imu"].get("warnings"), by_id["scans_imu"]  # every scan has its IMU row
    key = {p.stage_id: p.key for p in runner.plan()}["scans_imu"]
    joined = runner.cache.load(key, "out").df
    assert joined["gz"].null_count() == 0 and "source_right" not in joined.columns  # joined by source
    assert joined["gz"].to_numpy() == pytest.approx(np.sin(joined["t"].to_numpy()), abs=1e-6)


@pytest.mark.slow
def test_path_b_snippet_runs(project, monkeypatch):
    _, path_b, _ = guide_stage_lists()
    summary, _ = run(merged(EXAMPLES / "robot_response.yaml", path_b), project, monkeypatch)
    assert {s["status"] for s in summary["stages"]} == {"run"}


def test_simulator_snippets_validate():
    _, _, simulator = guide_stage_lists()
    pm = PluginManager(load_entry_points=False)
    for text in simulator:
        stage = {"id": "runs", "uses": "scitos.simulate", **yaml.safe_load(text)}
        pipeline = pipeline_from_dict({"name": "snippet", "stages": [stage]}, pm, base_dir=ROOT)
        assert [p.action for p in Runner(pipeline, pm).plan()] in (["run"], ["hit"])


def test_readme_configs_load_and_plan(tmp_path):
    pm = PluginManager(load_entry_points=False)
    configs = [t for _, t in snippets(README) if re.search(r"^stages:", t, re.M)]
    assert configs
    for text in configs:
        doc = yaml.safe_load(text)
        if any(not (README.parent / "docs" / "tutorial" / p).exists() for p in doc.get("plugins", [])):
            doc.pop("plugins")  # the reader's own files (my_plugin.py, my_pkg.plugin)
        elif doc.get("plugins"):
            continue  # the tutorial's config: test_readme.py runs it with its plugin
        path = tmp_path / f"{doc['name']}.yaml"
        path.write_text(yaml.safe_dump(doc))
        (tmp_path / "pyproject.toml").touch()
        pipeline = load_pipeline(path, pm)
        assert len(Runner(pipeline, pm).plan()) == len(doc["stages"])
