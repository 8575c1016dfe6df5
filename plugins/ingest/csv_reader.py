"""Read one CSV log into an Arrow IPC part with polars: episode, t, ranges, and the other columns.

Ranges come either as one list-valued column (JSON ``[0.5, 0.6]``, or values
separated by spaces, commas or semicolons) or as wide per-beam columns
sharing a prefix (``r_0 .. r_681``, ordered by their number). Like the MCAP
reader, problems are returned in the report (file, line, column) and the
stage decides whether to fail or skip. Beside the time and the ranges, a column
of numbers may hold only finite numbers (``nan``, ``inf`` or a NUL byte there is
an error at its line), and a last line cut short (the file ends mid-row, without
a newline) is an error too; a column of mostly text is kept as text.
"""

from __future__ import annotations

import contextlib
import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl


@dataclass(frozen=True)
class CsvOptions:
    """What the columns mean (the stage's params, flattened)."""

    columns: tuple[tuple[str, str], ...] = ()  # renames (csv name, new name)
    episode: str | None = None
    ranges: str | None = None  # list column name, or prefix of wide columns
    time: str | None = None
    beams: int | None = None
    no_return: str = "keep"  # range_max | drop | keep | error
    range_max: float | None = None  # for no_return: range_max when there is no range_max column
    separator: str = ","


@dataclass(frozen=True)
class CsvJob:
    path: str
    stem: str
    part: str
    options: CsvOptions = CsvOptions()


@dataclass
class CsvReport:
    source: str
    part: str | None = None
    rows: int = 0
    beams: int | None = None
    rows_dropped: int = 0
    beams_no_return: int = 0
    episodes: int = 0
    notes: list[str] = field(default_factory=list)
    error: str | None = None
    where: str | None = None


class _Problem(Exception):
    def __init__(self, message: str, where: str | None = None):
        super().__init__(message)
        self.message, self.where = message, where


def _line(row: int) -> str:
    return f"line {row + 2}"  # 0-based data row -> 1-based line after the header


def _need(df: pl.DataFrame, name: str, role: str) -> None:
    if name not in df.columns:
        raise _Problem(
            f"no {role} column {name!r} (columns: {', '.join(df.columns)})",
            where=f"column {name!r}",
        )


def _as_float(df: pl.DataFrame, name: str) -> pl.Series:
    """Column ``name`` as Float64; a value that is not a number is an error naming its line."""
    col = df[name]
    if col.dtype.is_numeric():
        return col.cast(pl.Float64)
    cast = col.cast(pl.Float64, strict=False)
    bad = cast.is_null() & col.is_not_null()
    if bad.any():
        row = int(bad.arg_true()[0])
        raise _Problem(
            f"value {col[row]!r} is not a number", where=f"{_line(row)}, column {name!r}"
        )
    return cast


def _data_column(col: pl.Series) -> pl.Series:
    """A column beside the time and the ranges, checked: a NUL byte, or a value in a column of numbers
    that is not a finite number (``nan``, ``inf``, ``1.2.3``), is an error naming its line.

    polars reads such a column as text, which used to surface only at ``narmax.regressors`` as
    "column 'u' must be numeric, got String". A column whose values are mostly not numbers is
    text (a label, a note) and is kept as it is; one of numbers only becomes Float64.
    """
    if col.dtype != pl.String:
        return col
    nul = col.str.contains("\x00", literal=True).fill_null(False)
    if nul.any():
        row = int(nul.arg_true()[0])
        raise _Problem(f"value {col[row][:40]!r} holds a NUL byte (a damaged file?)",
                       where=f"{_line(row)}, column {col.name!r}")
    values = col.cast(pl.Float64, strict=False)
    present = int(col.is_not_null().sum())
    if int(values.is_not_null().sum()) * 2 <= present:
        return col
    bad = col.is_not_null() & ~values.is_finite().fill_null(False)
    if bad.any():
        row = int(bad.arg_true()[0])
        raise _Problem(f"value {col[row][:40]!r} is not a finite number, in a column of numbers",
                       where=f"{_line(row)}, column {col.name!r}")
    return values


def _check_last_row(path: str, separator: str, df: pl.DataFrame) -> None:
    """A file cut while it was written ends mid-row: its last line, without a newline, lacks fields.

    polars fills the missing fields with nulls, so such a row would be read as data. Only the
    last line can be cut this way; it is read again (at most 1 MB from the end) and split by
    the csv module, which knows quoted fields.
    """
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(max(0, size - 1_048_576))
        tail = fh.read()
    if tail.endswith((b"\n", b"\r")) or b"\n" not in tail:
        return
    last = tail.rsplit(b"\n", 1)[1].decode("utf-8", errors="replace")
    fields = next(csv.reader([last], delimiter=separator), [])
    if 0 < len(fields) < df.width:
        raise _Problem(f"the file ends mid-row: its last line has {len(fields)} of {df.width} fields "
                       f"({last[:40]!r}, without a newline); was it cut while being written?",
                       where=f"{_line(df.height - 1)}, column {df.columns[len(fields) - 1]!r}")


def _wide_columns(df: pl.DataFrame, prefix: str) -> list[str]:
    cols = []
    for c in df.columns:
        if c.startswith(prefix) and c[len(prefix) :].isdigit():
            cols.append((int(c[len(prefix) :]), c))
    return [c for _, c in sorted(cols)]


def _ranges(df: pl.DataFrame, spec: str, beams: int | None) -> tuple[np.ndarray, list[str]]:
    """(rows, beams) float32 ranges and the source columns they came from."""
    if spec in df.columns:
        raw = df[spec]
        if raw.dtype == pl.String:
            parts = (
                raw.str.strip_chars("[]() \t")
                .str.replace_all(r"[,;\s]+", " ")
                .str.strip_chars(" ")
                .str.split(" ")
            )
            lists = parts.cast(pl.List(pl.Float32), strict=False)
            bad = (lists.list.eval(pl.element().is_null()).list.any()) & parts.is_not_null()
            bad = bad | (lists.is_null() & raw.is_not_null())
            # "null" in JSON means a value JSON could not carry (NaN/inf): read it as NaN
            is_null_word = parts.list.eval(pl.element().str.to_lowercase() == "null").list.any()
            if (bad & ~is_null_word.fill_null(False)).any():
                row = int((bad & ~is_null_word.fill_null(False)).arg_true()[0])
                raise _Problem(
                    f"ranges value {raw[row][:60]!r} is not a list of numbers",
                    where=f"{_line(row)}, column {spec!r}",
                )
            lists = lists.list.eval(pl.element().fill_null(float("nan")))
        elif isinstance(raw.dtype, pl.List | pl.Array):
            lists = raw.cast(pl.List(pl.Float32))
        else:
            raise _Problem(
                f"ranges column has type {raw.dtype}, expected a list", where=f"column {spec!r}"
            )
        if raw.is_null().any():
            row = int(raw.is_null().arg_true()[0])
            raise _Problem("ranges value is empty", where=f"{_line(row)}, column {spec!r}")
        lengths = lists.list.len()
        want = beams if beams is not None else int(lengths[0])
        off = lengths != want
        if off.any():
            row = int(off.arg_true()[0])
            raise _Problem(
                f"ragged ranges: {int(lengths[row])} values, expected {want}",
                where=f"{_line(row)}, column {spec!r}",
            )
        arr = np.asarray(lists.to_list(), dtype=np.float32).reshape(len(df), want)
        return arr, [spec]
    wide = _wide_columns(df, spec)
    if not wide:
        raise _Problem(
            f"no ranges column {spec!r} and no columns {spec}0, {spec}1, ... "
            f"(columns: {', '.join(df.columns[:20])}{' ...' if df.width > 20 else ''})",
            where=f"column {spec!r}",
        )
    numbers = [int(c[len(spec) :]) for c in wide]
    if numbers != list(range(len(numbers))):
        missing = sorted(set(range(max(numbers) + 1)) - set(numbers))
        raise _Problem(
            f"wide ranges columns are not {spec}0..{spec}{max(numbers)}: missing {missing[:5]}"
        )
    if beams is not None and len(wide) != beams:
        raise _Problem(f"{len(wide)} wide ranges columns {spec}0.., expected {beams} beams")
    cols = [_as_float(df, c).cast(pl.Float32).to_numpy() for c in wide]
    arr = np.column_stack(cols).astype(np.float32)
    nulls = np.isnan(arr) & np.column_stack([df[c].is_null().to_numpy() for c in wide])
    if nulls.any():
        row, col = (int(i[0]) for i in np.nonzero(nulls))
        raise _Problem("missing range value", where=f"{_line(row)}, column {wide[col]!r}")
    return arr, wide


def _read(job: CsvJob, rep: CsvReport) -> None:
    opt = job.options
    if Path(job.path).stat().st_size == 0:
        raise _Problem("empty file (0 bytes)")
    try:
        df = pl.read_csv(job.path, separator=opt.separator, infer_schema_length=10_000)
    except pl.exceptions.NoDataError:
        raise _Problem("empty file (no header)") from None
    except pl.exceptions.PolarsError as exc:
        raise _Problem(f"not a readable CSV file: {exc}") from None
    if df.height == 0:
        raise _Problem("no data rows (only a header)")
    _check_last_row(job.path, opt.separator, df)
    for old, _new in opt.columns:
        _need(df, old, "renamed")
    try:
        df = df.rename(dict(opt.columns))
    except pl.exceptions.PolarsError as exc:  # e.g. a rename onto an existing column
        raise _Problem(f"cannot apply the column renames {dict(opt.columns)}: {exc}") from None
    out: list[pl.Series] = []
    if opt.episode is not None:
        _need(df, opt.episode, "episode")
        ep = df[opt.episode].cast(pl.String)
        if ep.is_null().any():
            row = int(ep.is_null().arg_true()[0])
            raise _Problem("empty episode value", where=f"{_line(row)}, column {opt.episode!r}")
        out.append(ep.alias("episode"))
    else:
        out.append(pl.Series("episode", [job.stem] * df.height, dtype=pl.String))
    used = {opt.episode} if opt.episode else set()
    if opt.time is not None:
        _need(df, opt.time, "time")
        t = _as_float(df, opt.time)
        if t.is_null().any():
            row = int(t.is_null().arg_true()[0])
            raise _Problem("empty time value", where=f"{_line(row)}, column {opt.time!r}")
        finite = np.isfinite(t.to_numpy())
        if not finite.all():
            row = int(np.flatnonzero(~finite)[0])
            raise _Problem(
                f"time value {t[row]} is not a finite number",
                where=f"{_line(row)}, column {opt.time!r}",
            )
        out.append(t.alias("t"))
        used.add(opt.time)
    keep = np.ones(df.height, dtype=bool)
    if opt.ranges is not None:
        arr, cols = _ranges(df, opt.ranges, opt.beams)
        used.update(cols)
        rep.beams = arr.shape[1]
        arr = _no_return(arr, df, opt, rep, keep)
        out.append(pl.Series("ranges", arr, dtype=pl.Array(pl.Float32, arr.shape[1])))
    rest = [_data_column(df[c]) for c in df.columns if c not in used and c not in {s.name for s in out}]
    table = pl.DataFrame(out + rest)
    if "source" not in table.columns:
        table = table.with_columns(pl.lit(job.path).alias("source"))
    if not keep.all():
        table = table.filter(pl.Series(keep))
    rep.rows = table.height
    rep.episodes = table["episode"].n_unique()
    table.write_ipc(job.part)
    rep.part = job.part


def _no_return(
    arr: np.ndarray, df: pl.DataFrame, opt: CsvOptions, rep: CsvReport, keep: np.ndarray
) -> np.ndarray:
    """Apply the no-return policy to NaN/inf ranges (counted in the report)."""
    bad = ~np.isfinite(arr)
    if not bad.any():
        return arr
    rep.beams_no_return = int(bad.sum())
    rows = bad.any(axis=1)
    if opt.no_return == "error":
        raise _Problem(
            f"{rep.beams_no_return} NaN/inf ranges; set no_return to range_max, drop or keep",
            where=_line(int(np.flatnonzero(rows)[0])),
        )
    if opt.no_return == "drop":
        keep &= ~rows
        rep.rows_dropped = int(rows.sum())
    elif opt.no_return == "range_max":
        if "range_max" in df.columns:
            rmax = _as_float(df, "range_max").to_numpy()[:, None]
        elif opt.range_max is not None:
            rmax = np.full((len(arr), 1), opt.range_max)
        else:
            raise _Problem(
                "no_return: range_max needs a range_max column or the range_max parameter"
            )
        arr = np.where(bad, np.broadcast_to(rmax, arr.shape), arr).astype(np.float32)
    return arr


def read_csv_file(job: CsvJob) -> CsvReport:
    """Read one CSV file into the Arrow IPC part ``job.part``; problems go in the report."""
    rep = CsvReport(source=job.path)
    try:
        _read(job, rep)
    except _Problem as p:
        rep.error, rep.where, rep.part = p.message, p.where, None
        with contextlib.suppress(FileNotFoundError):
            Path(job.part).unlink()
    return rep
