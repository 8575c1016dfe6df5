"""ingest.csv on degenerate files: missing columns, wrong types, empty files, ragged ranges, bad bytes.

Each bad file is a ``DataError`` naming the file (and the line and column where there is one) with
``on_error: fail``; with ``on_error: skip`` it is skipped with that reason in a warning and a good
file beside it reads exactly as it does alone. Documented behaviours (kept as they are) are
asserted as such.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pytest

from pipeline import DataError, SimpleContext
from tests.robustness.helpers import has_stages

pytestmark = pytest.mark.skipif(not has_stages("ingest.csv"), reason="ingest.csv is not registered yet")

GOOD = "t,ranges,v,omega\n0.0,\"1.0 2.0 3.0\",0.1,0.0\n0.25,\"1.5 2.5 3.5\",0.2,-0.1\n"
PARAMS = {"time": "t", "ranges": "ranges"}

# name -> (file bytes, extra params, error text, where text or None)
BAD: dict[str, tuple[bytes, dict, str, str | None]] = {
    "zero bytes": (b"", {}, "empty file", None),
    "only newlines": (b"\n\n\n", {}, "empty file", None),
    "header only": (b"t,ranges\n", {}, "no data rows", None),
    "missing time column": (b"time,ranges\n0,\"1 2 3\"\n", {}, "no time column 't'", "column 't'"),
    "missing ranges column": (b"t,r\n0,\"1 2 3\"\n", {}, "no ranges column 'ranges'", "column 'ranges'"),
    "missing episode column": (GOOD.encode(), {"episode": "ep"}, "no episode column 'ep'", "column 'ep'"),
    "rename of a missing column": (GOOD.encode(), {"columns": {"vel": "v"}}, "no renamed column 'vel'", None),
    "text in the time column": (b"t,ranges\n0,\"1 2 3\"\nsoon,\"1 2 3\"\n", {}, "'soon' is not a number",
                                "line 3, column 't'"),
    "empty time value": (b"t,ranges\n0,\"1 2 3\"\n,\"1 2 3\"\n", {}, "empty time value", "line 3"),
    "text in the ranges": (b"t,ranges\n0,\"1 x 3\"\n", {}, "not a list of numbers", "line 2, column 'ranges'"),
    "empty ranges value": (b"t,ranges\n0,\"1 2 3\"\n1,\n", {}, "ranges value is empty", "line 3"),
    "empty list": (b"t,ranges\n0,[]\n", {}, "not a list of numbers", "line 2"),
    "ragged ranges": (b"t,ranges\n0,\"1 2 3\"\n1,\"1 2\"\n", {}, "ragged ranges: 2 values, expected 3", "line 3"),
    "beam count differs from the parameter": (GOOD.encode(), {"beams": 4}, "ragged ranges: 3 values, expected 4",
                                              "line 2"),
    "wide columns with a gap": (b"t,r_0,r_2\n0,1,2\n", {"ranges": "r_"}, "missing [1]", None),
    "wide column with a blank": (b"t,r_0,r_1\n0,1,\n", {"ranges": "r_"}, "missing range value", "line 2, column 'r_1'"),
    "wide column with text": (b"t,r_0,r_1\n0,1,far\n", {"ranges": "r_"}, "'far' is not a number", "column 'r_1'"),
    "more fields than the header": (b"t,ranges\n0,\"1 2 3\",9\n", {}, "not a readable CSV file", None),
    "unterminated quote": (b"t,ranges\n0,\"1 2 3\n", {}, "not a readable CSV file", None),
    "non-UTF-8 bytes": (b"t,ranges\n0,\"1 2 \xff\"\n", {}, "not a readable CSV file", None),
    "wrong separator": (b"t;ranges\n0;\"1 2 3\"\n", {}, "no time column 't'", None),
    "empty episode value": (b"ep,t,ranges\n,0,\"1 2 3\"\n", {"episode": "ep"}, "empty episode value", "line 2"),
    "NaN range with no_return error": (b"t,ranges\n0,\"1 nan 3\"\n", {"no_return": "error"}, "NaN/inf ranges",
                                       "line 2"),
    "range_max policy without a range_max": (b"t,ranges\n0,\"1 inf 3\"\n", {"no_return": "range_max"},
                                             "needs a range_max column", None),
    # issue 29 (weak 11): these were read as text and reported at narmax.regressors, without file or line
    "nan text in a data column": (b"t,ranges,u\n0,\"1 2 3\",1.0\n1,\"1 2 3\",nan\n2,\"1 2 3\",0.5\n", {},
                                  "'nan' is not a finite number", "line 3, column 'u'"),
    "inf text in a data column": (b"t,ranges,u\n0,\"1 2 3\",1.0\n1,\"1 2 3\",2.0\n2,\"1 2 3\",-Inf\n", {},
                                  "'-Inf' is not a finite number", "line 4, column 'u'"),
    "a NUL byte in a value": (b"t,ranges,u\n0,\"1 2 3\",1.0\n1,\"1 2 3\",1.\x005\n", {}, "holds a NUL byte",
                              "line 3, column 'u'"),
    "the last row cut mid-value": (b"t,ranges,u,w\n0,\"1 2 3\",1.0,2.0\n1,\"1 2 3\",1.", {},
                                   "the file ends mid-row: its last line has 3 of 4 fields", "line 3, column 'u'"),
}


def read(folder: Path, on_error: str = "fail", **extra) -> tuple[pl.DataFrame, SimpleContext]:
    from plugins.ingest.stages import IngestCsvParams, ingest_csv

    ctx = SimpleContext(stage_id="csv", files_dir=folder / "_files", scratch_dir=folder / "_scratch")
    params = IngestCsvParams(path=str(folder / "in"), on_error=on_error, **{**PARAMS, **extra})
    table = ingest_csv({}, params, ctx)
    return (table.df.collect() if isinstance(table.df, pl.LazyFrame) else table.df), ctx


def folder_with(tmp_path: Path, files: dict[str, bytes]) -> Path:
    (tmp_path / "in").mkdir(parents=True)
    for name, data in files.items():
        (tmp_path / "in" / name).write_bytes(data)
    return tmp_path


@pytest.mark.parametrize("name", list(BAD))
def test_a_bad_file_is_a_data_error_naming_file_and_place(tmp_path, name):
    data, extra, message, where = BAD[name]
    folder = folder_with(tmp_path, {"bad.csv": data})
    with pytest.raises(DataError) as info:
        read(folder, **extra)
    assert info.value.source == str(folder / "in" / "bad.csv")
    assert message in info.value.detail, str(info.value)
    if where is not None:
        assert where in (info.value.where or ""), str(info.value)


@pytest.mark.parametrize("name", [n for n in BAD if set(BAD[n][1]) <= {"no_return"}])  # params GOOD satisfies
def test_with_skip_a_bad_file_leaves_the_good_one_intact(tmp_path, name):
    data, extra, message, _ = BAD[name]
    alone, _ = read(folder_with(tmp_path / "alone", {"a_good.csv": GOOD.encode()}), **extra)
    both, ctx = read(folder_with(tmp_path / "both", {"a_good.csv": GOOD.encode(), "bad.csv": data}), "skip", **extra)
    assert both.drop("source").equals(alone.drop("source"))
    assert ctx.metrics["files_skipped"] == 1 and ctx.metrics["files_read"] == 1
    assert any(w.startswith("skipped ") and "bad.csv" in w and message in w for w in ctx.warnings), ctx.warnings


def test_all_files_bad_with_skip_is_one_error(tmp_path):
    folder = folder_with(tmp_path, {"a.csv": b"", "b.csv": b"t,ranges\n"})
    with pytest.raises(DataError, match="none of the 2 files could be read"):
        read(folder, "skip")


def test_documented_behaviours(tmp_path):
    """Kept as they are, as ingest.csv documents: NaN ranges (no_return: keep), other columns as typed."""
    folder = folder_with(tmp_path, {"f.csv": b"t,ranges,v,note\n0,\"1 nan inf\",0.1,x\n"})
    df, ctx = read(folder)
    assert df["ranges"].to_list()[0][0] == 1.0 and df["ranges"].to_list()[0][2] == float("inf")
    assert ctx.metrics["beams_no_return"] == 2
    assert df["note"].dtype == pl.String and df["episode"].to_list() == ["f"]
    dropped, ctx = read(folder, no_return="drop")
    assert dropped.height == 0 and ctx.metrics["rows_dropped"] == 1


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_a_non_finite_time_is_an_error(tmp_path, value):
    """Found by this suite ('nan'/'inf' times were ingested silently); fixed in ingest.csv ee818f7."""
    folder = folder_with(tmp_path, {"f.csv": f"t,ranges\n0,\"1 2 3\"\n{value},\"1 2 3\"\n".encode()})
    with pytest.raises(DataError, match="line 3"):
        read(folder)
