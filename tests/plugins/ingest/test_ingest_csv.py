"""ingest.csv: list and wide ranges, renames, episodes, bad input named by file, line and column."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline import DataError, SimpleContext
from plugins.ingest.stages import IngestCsvParams, ingest_csv


def run(tmp_path: Path, **params) -> tuple[pl.DataFrame, SimpleContext]:
    ctx = SimpleContext(scratch_dir=tmp_path / "scratch")
    return ingest_csv({}, IngestCsvParams(**params), ctx).df.collect(), ctx


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


RANGES = np.array([[0.5, 1.25, 2.0, np.inf], [0.75, 1.5, 3.0, 3.5], [1.0, 1.0, 1.0, 1.0]])


def test_json_list_column_with_renames_and_one_episode_per_file(tmp_path):
    lines = ["stamp,laser,linear,angular,note"]
    for k, r in enumerate(RANGES):
        values = json.dumps([float(x) for x in r])  # inf becomes Infinity, as json.dumps writes it
        lines.append(f'{0.1 * k},"{values}",{0.2},{-0.1 * k},n{k}')
    path = write(tmp_path / "run7.csv", "\n".join(lines) + "\n")
    df, ctx = run(
        tmp_path,
        path=str(path),
        columns={"linear": "v", "angular": "omega"},
        ranges="laser",
        time="stamp",
    )
    assert df.columns == ["episode", "t", "ranges", "v", "omega", "note", "source"]
    assert df.schema["ranges"] == pl.Array(pl.Float32, 4)
    np.testing.assert_array_equal(df["ranges"].to_numpy(), RANGES.astype(np.float32))
    assert df["episode"].unique().to_list() == ["run7"]
    assert df["omega"].to_list() == pytest.approx([0.0, -0.1, -0.2])
    assert ctx.metrics["rows"] == 3 and ctx.metrics["beams_no_return"] == 1


def test_space_separated_list_and_episode_column_across_files(tmp_path):
    folder = tmp_path / "logs"
    folder.mkdir()
    write(folder / "a.csv", "run,t,ranges\n1,0.0,0.5 1.0 1.5\n1,0.1,0.5 1.0 1.6\n2,0.0,2 2 2\n")
    write(folder / "b.csv", "run,t,ranges\n3,0.0,[1; 1; 1]\n")
    df, ctx = run(tmp_path, path=str(folder), episode="run", ranges="ranges", time="t")
    assert df.height == 4 and df["episode"].to_list() == ["1", "1", "2", "3"]
    assert df["ranges"].to_numpy()[1].tolist() == pytest.approx([0.5, 1.0, 1.6])
    assert ctx.metrics["files_read"] == 2 and ctx.metrics["episodes"] == 3


def test_wide_per_beam_columns_in_numeric_order(tmp_path):
    header = ",".join(["t"] + [f"r_{i}" for i in (2, 0, 1, 10, 3, 4, 5, 6, 7, 8, 9)])
    row = ",".join(["0.5"] + [str(i) for i in (2, 0, 1, 10, 3, 4, 5, 6, 7, 8, 9)])
    path = write(tmp_path / "wide.csv", f"{header},v\n{row},0.3\n")
    df, _ = run(tmp_path, path=str(path), ranges="r_", time="t")
    assert df["ranges"].to_numpy()[0].tolist() == list(range(11))
    assert df.columns == ["episode", "t", "ranges", "v", "source"]


def test_no_return_policies(tmp_path):
    path = write(
        tmp_path / "nr.csv", "t,range_max,ranges\n0,4.0,1 inf 2\n1,4.0,1 1 1\n2,4.0,nan 1 1\n"
    )
    df, _ = run(tmp_path, path=str(path), ranges="ranges", time="t", no_return="range_max")
    assert df["ranges"].to_numpy()[:, :2].tolist() == [[1, 4], [1, 1], [4, 1]]
    dropped, ctx = run(tmp_path, path=str(path), ranges="ranges", no_return="drop")
    assert dropped.height == 1 and ctx.metrics["rows_dropped"] == 2
    assert any("2 rows" in w for w in ctx.warnings)
    with pytest.raises(DataError, match=r"nr.csv, line 2: 2 NaN/inf ranges"):
        run(tmp_path, path=str(path), ranges="ranges", no_return="error")


def test_bad_files_name_file_line_and_column(tmp_path):
    write(tmp_path / "ragged.csv", "t,ranges\n0,1 2 3\n1,1 2\n")
    write(tmp_path / "types.csv", "t,ranges\n0,1 2\nsoon,1 2\n")
    write(tmp_path / "junkrange.csv", "t,ranges\n0,1 2\n1,1 x\n")
    write(tmp_path / "nocol.csv", "time,ranges\n0,1 2\n")
    write(tmp_path / "empty.csv", "")
    write(tmp_path / "header.csv", "t,ranges\n")
    write(tmp_path / "inftime.csv", "t,ranges\n0,1 2\ninf,1 2\n")
    write(tmp_path / "clash.csv", "t,time,ranges\n0,1,1 2\n")
    write(tmp_path / "good.csv", "t,ranges\n0,1 2\n")
    cases = {
        "ragged.csv": r"ragged.csv, line 3, column 'ranges': ragged ranges: 2 values, expected 3",
        "types.csv": r"types.csv, line 3, column 't': value 'soon' is not a number",
        "junkrange.csv": r"junkrange.csv, line 3, column 'ranges': ranges value '1 x' is not a list of numbers",
        "nocol.csv": r"nocol.csv, column 't': no time column 't' \(columns: time, ranges\)",
        "empty.csv": r"empty.csv: empty file",
        "header.csv": r"header.csv: no data rows",
        "inftime.csv": r"inftime.csv, line 3, column 't': time value inf is not a finite number",
    }
    with pytest.raises(
        DataError, match=r"clash.csv: cannot apply the column renames \{'time': 't'\}"
    ):
        run(tmp_path, path=str(tmp_path / "clash.csv"), columns={"time": "t"})
    for name, message in cases.items():
        with pytest.raises(DataError, match=message):
            run(tmp_path, path=str(tmp_path / name), ranges="ranges", time="t")
    df, ctx = run(
        tmp_path, path=str(tmp_path / "*.csv"), ranges="ranges", time="t", on_error="skip", beams=2
    )
    assert df.height == 2 and ctx.metrics["files_skipped"] == 7  # good.csv, and clash.csv unrenamed
    assert all(any(name in w for w in ctx.warnings) for name in cases)
    with pytest.raises(DataError, match="no files match"):
        run(tmp_path, path=str(tmp_path / "missing_*.csv"))
    with pytest.raises(DataError, match=r"nope.csv: no files match \(no such file or folder\)"):
        run(tmp_path, path=str(tmp_path / "nope.csv"))
