"""MCAP ingest under random truncation and byte flips of valid files.

Three clean files: two written by the simulator (``scitos.simulate``: zstd chunks) and one
re-encoded by mcap-ros2-support's writer (small uncompressed chunks: truncation leaves whole
chunks to recover, and flipped bytes land in message
payloads). One file is damaged per example and read beside the two clean ones. Promised:

- never a hang (a per-example alarm), never an exception other than a ``DataError`` naming the file;
- with ``on_error: skip`` the clean files' rows are identical to a clean run;
- the damaged file is skipped with a warning naming it, or its rows are a subset of its clean rows
  (a correct partial read), and a partial read is reported (``files_partial`` and a warning).

A byte flipped inside a chunk's message data must not be read as a valid range: the reader
validates chunk CRCs (a targeted test flips one exponent bit of a finite range).
"""

from __future__ import annotations

import shutil
import signal
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline import DataError, SimpleContext
from tests.robustness.helpers import fuzz_settings, has_stages

pytestmark = pytest.mark.skipif(not has_stages("scitos.simulate", "ingest.mcap"),
                                reason="scitos.simulate and ingest.mcap are needed")

TIMEOUT_S = 20


@contextmanager
def deadline(seconds: int) -> Iterator[None]:
    """Fail instead of hanging: SIGALRM interrupts the reader's Python loop."""

    def on_alarm(signum, frame):
        raise TimeoutError(f"ingest did not finish within {seconds} s (a hang)")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _reencode_with_mcap_ros2(src: Path, dst: Path) -> None:
    """The same messages, decoded and written again by mcap-ros2-support (no compression)."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.writer import Writer

    def as_dict(msg):
        if isinstance(msg, list | tuple):
            return [as_dict(m) for m in msg]
        if hasattr(msg, "__slots__"):
            return {k: as_dict(getattr(msg, k)) for k in msg.__slots__}
        return msg

    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        writer = Writer(out, chunk_size=8192, compression=CompressionType.NONE)  # ~10 chunks
        schemas = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            if schema.name not in schemas:
                schemas[schema.name] = writer.register_msgdef(schema.name, schema.data.decode())
            writer.write_message(channel.topic, schemas[schema.name], as_dict(decoded),
                                 log_time=message.log_time, publish_time=message.publish_time)
        writer.finish()


class Clean(dict):
    """The clean files and their rows (a short repr: hypothesis prints it on failure)."""

    def __repr__(self) -> str:
        return f"Clean({[f.name for f in self['files']]})"


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Clean:
    """Three valid files and the rows a clean ingest gives for each."""
    from plugins.scitos.stages import SimulateParams, scitos_simulate

    root = tmp_path_factory.mktemp("mcap_clean")
    out = scitos_simulate({}, SimulateParams(episodes=2, seed=5, plot=False, max_time=6),
                   SimpleContext(files_dir=root / "sim", scratch_dir=root / "sim_scratch"))
    files = [Path(p) for p in out["logs"].df["path"]]
    ros2 = root / "sim" / "ros2_copy.mcap"
    _reencode_with_mcap_ros2(files[0], ros2)
    files.append(ros2)
    df, ctx = ingest(files, root / "clean_run", "fail")
    assert ctx.metrics["files_read"] == 3 and ctx.metrics["files_partial"] == 0
    return Clean(files=files, rows={f.name: rows_of(df, f.name) for f in files})


def ingest(files: list[Path], work: Path, on_error: str) -> tuple[pl.DataFrame, SimpleContext]:
    from plugins.ingest.stages import IngestMcapParams, ingest_mcap

    work.mkdir(parents=True, exist_ok=True)
    folder = work / "in"
    folder.mkdir(exist_ok=True)
    for f in files:  # a damaged copy already in the folder stays
        if not (folder / f.name).exists():
            shutil.copy(f, folder / f.name)
    ctx = SimpleContext(stage_id="scans", files_dir=work / "files", scratch_dir=work / "scratch")
    params = IngestMcapParams(path=str(folder), on_error=on_error)
    with deadline(TIMEOUT_S):
        table = ingest_mcap({}, params, ctx)
        df = table.df.collect() if isinstance(table.df, pl.LazyFrame) else table.df
    return df, ctx


def rows_of(df: pl.DataFrame, name: str) -> pl.DataFrame:
    """One file's rows, without the columns that name the file's folder."""
    return df.filter(pl.col("source").str.ends_with("/" + name)).drop("source").sort("t")


def damage(data: bytes, kind: str, draw) -> bytes:
    out = bytearray(data)
    if kind in ("flip", "truncate_and_flip"):
        for i in draw(st.lists(st.integers(0, len(data) - 1), min_size=1, max_size=4)):
            out[i] ^= draw(st.integers(1, 255))
    if kind in ("truncate", "truncate_and_flip"):
        out = out[: draw(st.integers(0, len(data) - 1))]
    return bytes(out)


@st.composite
def damaged_case(draw, kinds: tuple[str, ...]):
    return draw(st.integers(0, 2)), draw(st.sampled_from(kinds)), draw(st.data())


COUNT = {"mcap": 0, "skipped": 0, "partial": 0, "complete": 0}  # outcomes, for the README


def write_damaged(victim: Path, work: Path, kind: str, data) -> Path:
    """A damaged copy of ``victim`` in ``work/in``, beside which the clean files are read."""
    (work / "in").mkdir()
    damaged = work / "in" / victim.name
    damaged.write_bytes(damage(victim.read_bytes(), kind, data.draw))
    return damaged


def check_skip_run(clean: dict, which: int, kind: str, data) -> None:
    files: list[Path] = clean["files"]
    victim = files[which]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        damaged = write_damaged(victim, work, kind, data)
        df, ctx = ingest(files, work, "skip")  # a DataError here (all files unreadable) cannot happen
        for f in files:  # the clean files are untouched by their neighbour's damage
            if f is not victim:
                assert rows_of(df, f.name).equals(clean["rows"][f.name]), f"{f.name} changed"
        got, ref = rows_of(df, victim.name), clean["rows"][victim.name]
        skipped = [w for w in ctx.warnings if w.startswith(f"skipped {damaged}")]
        if skipped:
            assert got.height == 0 and ctx.metrics["files_skipped"] == 1
            COUNT["skipped"] += 1
            return
        assert ctx.metrics["files_read"] == 3
        # a correct partial read: every row it kept is a clean row, and a shortfall is reported
        assert got.join(ref, on=got.columns, how="anti", nulls_equal=True).height == 0, (
            f"{kind} of {victim.name}: rows with numbers not in the clean file")
        assert got.height <= ref.height
        COUNT["partial" if got.height < ref.height else "complete"] += 1
        if got.height < ref.height:
            assert ctx.metrics["files_partial"] == 1, ctx.metrics
            assert any(str(damaged) in w and "truncated" in w for w in ctx.warnings), ctx.warnings


@fuzz_settings(40)
@given(damaged_case(("truncate",)))
def test_truncated_files_are_skipped_or_read_as_a_reported_prefix(clean, case):
    which, kind, data = case
    COUNT["mcap"] += 1
    check_skip_run(clean, which, kind, data)


@pytest.mark.slow
@fuzz_settings(40)
@given(damaged_case(("flip", "truncate_and_flip")))
def test_flipped_bytes_are_a_per_file_error_or_a_correct_read(clean, case):
    """Chunk CRCs make a flipped payload byte an error; flips elsewhere (indexes, summary) may read."""
    which, kind, data = case
    COUNT["mcap"] += 1
    check_skip_run(clean, which, kind, data)


@fuzz_settings(25)
@given(damaged_case(("truncate",)))
def test_on_error_fail_names_the_truncated_file(clean, case):
    """With on_error: fail a truncated file is a DataError naming it, or a complete read."""
    which, kind, data = case
    COUNT["mcap"] += 1
    files: list[Path] = clean["files"]
    victim = files[which]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        damaged = write_damaged(victim, work, kind, data)
        try:
            df, _ = ingest(files, work, "fail")
        except DataError as exc:
            assert exc.source == str(damaged), str(exc)
            assert exc.detail
            return
        for f in files:
            assert rows_of(df, f.name).equals(clean["rows"][f.name])


@pytest.mark.parametrize("size", [1, 7])
def test_a_file_shorter_than_the_magic_is_skipped(clean, tmp_path, size):
    """Found by this suite (struct.error escaped the reader), fixed in ingest 0707185."""
    victim = clean["files"][0]
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / victim.name).write_bytes(victim.read_bytes()[:size])
    df, ctx = ingest(clean["files"], tmp_path, "skip")
    assert ctx.metrics["files_skipped"] == 1 and rows_of(df, victim.name).height == 0


def _payload_offset(path: Path) -> int:
    """Byte offset of a beam's range (float32) inside the first /scan message of an uncompressed file."""
    from mcap.reader import make_reader

    data = path.read_bytes()
    with open(path, "rb") as f:
        for _, _channel, message in make_reader(f).iter_messages(topics=["/scan"]):
            at = data.find(message.data)
            assert at > 0
            # ranges[682] (float32) end 4 bytes before the message (an empty intensities[]); take a
            # beam with a finite range (a no-return beam's inf would read the same flipped to NaN)
            start = at + len(message.data) - 4 - 4 * 682
            ranges = np.frombuffer(data[start : start + 4 * 682], "<f4")
            return start + 4 * int(np.flatnonzero(np.isfinite(ranges))[0])
    raise AssertionError("no scan")


def test_a_flipped_range_byte_is_not_silently_read(clean, tmp_path):
    victim = clean["files"][2]  # the uncompressed mcap-ros2-support file
    data = bytearray(victim.read_bytes())
    data[_payload_offset(victim) + 2] ^= 0x40  # an exponent bit of one float32 range
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / victim.name).write_bytes(bytes(data))
    try:
        df, ctx = ingest(clean["files"], tmp_path, "skip")
    except DataError:
        return
    got = rows_of(df, victim.name)
    if got.height:
        assert got.equals(clean["rows"][victim.name]), "a flipped byte changed a range without an error"


def _cut_after_a_scan(path: Path) -> int:
    """Byte offset just past the record of a /scan message whose /cmd_vel (same log time) follows it."""
    from mcap.reader import make_reader

    data = path.read_bytes()
    with open(path, "rb") as f:
        scans = [m for _, _c, m in make_reader(f).iter_messages(topics=["/scan"], log_time_order=False)]
    message = scans[len(scans) // 2]
    return data.find(message.data) + len(message.data)


def test_a_scan_whose_command_was_cut_off_gets_no_stale_command(clean, tmp_path):
    """Found by this suite (the last kept scan took the previous command), fixed in ingest 649c131."""
    victim = clean["files"][2]
    cut = _cut_after_a_scan(victim)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / victim.name).write_bytes(victim.read_bytes()[:cut])
    df, ctx = ingest(clean["files"], tmp_path, "skip")
    got, ref = rows_of(df, victim.name), clean["rows"][victim.name]
    assert 0 < got.height < ref.height and ctx.metrics["files_partial"] == 1
    assert got.join(ref, on=got.columns, how="anti", nulls_equal=True).height == 0
