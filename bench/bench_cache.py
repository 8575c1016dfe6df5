"""What integrity costs: content hashes and Parquet page checksums against writing and reading an entry.

Builds a table shaped like the ingest output (a 682-beam ``ranges`` list per
scan, millimetre-quantised, plus a few scalar columns) of ``--mb`` megabytes
in memory, then times, in this run and on this machine:

- writing it with polars' native writer (today's baseline) and with
  ``pipeline.parquet.write`` (pyarrow, page checksums), eager and streamed;
- hashing the written file with every candidate algorithm (hashlib's
  blake2b and sha256; xxhash's XXH3-128 and blake3 when installed), as a
  ratio to the time to write the entry (the issue's bound: < 10 %);
- reading it with polars and with ``pipeline.parquet.read`` (checksums
  verified), and the full verified load (hash + read) the runner does.

    python bench/bench_cache.py [--mb 1024] [--repeat 2]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline import parquet  # noqa: E402
from pipeline.integrity import file_hash  # noqa: E402

BEAMS = 682


def scans(mb: int) -> pl.DataFrame:
    """About ``mb`` MB of scans (float32 ranges in mm steps, like a Hokuyo), deterministic."""
    rows = max(1, mb * 2**20 // (BEAMS * 4 + 32))
    rng = np.random.default_rng(0)
    ranges = np.round(rng.uniform(0.02, 5.6, size=(rows, BEAMS)), 3).astype(np.float32)
    return pl.DataFrame({
        "episode": np.repeat(np.arange(rows // 1000 + 1), 1000)[:rows].astype(np.int32),
        "t": np.arange(rows) * 0.1,
        "v": rng.normal(0.3, 0.05, rows),
        "omega": rng.normal(0.0, 0.2, rows),
        "ranges": pl.Series("ranges", ranges).cast(pl.List(pl.Float32)),
    })


def best(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def hashers() -> dict[str, Callable[[Path], object]]:
    out: dict[str, Callable[[Path], object]] = {
        "blake2b (hashlib)": lambda p: file_hash(p, "blake2b"),
        "sha256 (hashlib)": lambda p: file_hash(p, "sha256"),
        "xxh3_128 (xxhash)": lambda p: file_hash(p, "xxh3_128"),
    }
    try:
        import blake3

        out["blake3 (blake3)"] = lambda p: blake3.blake3().update_mmap(p).digest()
    except ImportError:
        pass
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--mb", type=int, default=1024, help="size of the table in memory")
    ap.add_argument("--repeat", type=int, default=2, help="runs of each step (the best is kept)")
    args = ap.parse_args()
    df = scans(args.mb)
    tmp = Path(tempfile.mkdtemp(prefix="bench-cache-"))
    meta = {"narmax_pipe": "{}"}
    try:
        native, checked = tmp / "native.parquet", tmp / "checked.parquet"
        w_native = best(lambda: df.write_parquet(native, metadata=meta), args.repeat)
        w_checked = best(lambda: parquet.write(df, checked, meta), args.repeat)
        w_lazy_native = best(lambda: df.lazy().sink_parquet(native, metadata=meta), args.repeat)
        w_lazy_checked = best(lambda: parquet.write(df.lazy(), checked, meta), args.repeat)
        size = checked.stat().st_size
        print(f"table: {df.height} scans, {df.estimated_size() / 2**20:.0f} MiB in memory, "
              f"{size / 2**20:.0f} MiB as Parquet (zstd)")
        print(f"write, polars native (baseline):       {w_native:7.3f} s   1.00x")
        print(f"write, pyarrow + page checksums:       {w_checked:7.3f} s   {w_checked / w_native:.2f}x")
        print(f"sink (lazy), polars native:            {w_lazy_native:7.3f} s   {w_lazy_native / w_native:.2f}x")
        print(f"sink (lazy), pyarrow + page checksums: {w_lazy_checked:7.3f} s   {w_lazy_checked / w_native:.2f}x")
        print("hash of the written file, as a share of the checked write:")
        for name, fn in hashers().items():
            t = best(lambda fn=fn: fn(checked), args.repeat)
            print(f"  {name:20s} {t:7.3f} s   {size / t / 2**20:6.0f} MiB/s   {t / w_checked:6.1%} of the write")
        r_native = best(lambda: pl.read_parquet(checked), args.repeat)
        r_checked = best(lambda: parquet.read(checked), args.repeat)
        r_full = best(lambda: (file_hash(checked), parquet.read(checked)), args.repeat)
        print(f"read, polars native (baseline):        {r_native:7.3f} s   1.00x")
        print(f"read, pyarrow, checksums verified:     {r_checked:7.3f} s   {r_checked / r_native:.2f}x")
        print(f"verified load (xxh3 hash + read):      {r_full:7.3f} s   {r_full / r_native:.2f}x")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
