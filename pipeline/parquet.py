"""Parquet files of the cache: written with page checksums (CRC32), read with them verified.

Polars' own writer writes no page checksums and its reader checks none, so
tables go through pyarrow (``write_page_checksum=True`` and
``page_checksum_verification=True``), which polars converts to and from
without copying most columns. The cache's content hashes already cover
every file; the checksums inside the file also protect copies taken out of
the cache (``pipe export``, a colleague's ``cp``), and a reader that finds a
bad page names it. The cache itself reads with polars after checking the
content hash, which covers the same bytes at a fraction of the cost of a
checked read; :func:`read` is for files whose hash is not known.
``bench/bench_cache.py`` measures both paths against polars' native ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

COMPRESSION = "zstd"  # polars' default, kept so that entries stay the size they were


def _with_metadata(table: pa.Table, metadata: Mapping[str, str]) -> pa.Table:
    return table.replace_schema_metadata({**(table.schema.metadata or {}), **metadata})


def write(df: pl.DataFrame | pl.LazyFrame, path: Path, metadata: Mapping[str, str],
          row_group_size: int | None = None) -> int:
    """Write ``df`` to ``path`` with page checksums and key-value ``metadata``; return the row count.

    A ``LazyFrame`` is streamed batch by batch, so it is never collected whole;
    ``row_group_size`` bounds the rows of a row group (None: the writer's default).
    """
    if isinstance(df, pl.DataFrame):
        pq.write_table(_with_metadata(df.to_arrow(), metadata), path, compression=COMPRESSION,
                       write_page_checksum=True, use_dictionary=_dictionary_columns(df.schema),
                       row_group_size=row_group_size)
        return df.height
    if not hasattr(df, "collect_batches"):  # polars < 1.31: its native sink (no page checksums)
        df.sink_parquet(path, metadata=dict(metadata), row_group_size=row_group_size)
        return pq.read_metadata(path).num_rows
    rows = 0
    dictionary = _dictionary_columns(df.collect_schema())
    writer: pq.ParquetWriter | None = None
    try:
        for batch in df.collect_batches():
            table = batch.to_arrow()
            if writer is None:
                writer = _writer(path, table.schema, metadata, dictionary)
            writer.write_table(table, row_group_size=row_group_size)
            rows += batch.height
        if writer is None:  # no batch at all: an empty table of the plan's schema
            empty = pl.DataFrame(schema=df.collect_schema()).to_arrow()
            writer = _writer(path, empty.schema, metadata, dictionary)
            writer.write_table(empty)
    finally:
        if writer is not None:
            writer.close()
    return rows


def _writer(path: Path, schema: pa.Schema, metadata: Mapping[str, str],
            dictionary: list[str]) -> pq.ParquetWriter:
    schema = schema.with_metadata({**(schema.metadata or {}), **metadata})
    return pq.ParquetWriter(path, schema, compression=COMPRESSION, write_page_checksum=True,
                            use_dictionary=dictionary)


def _dictionary_columns(schema: pl.Schema) -> list[str]:
    """Top-level text columns, worth a dictionary; for floats it costs time and rarely pays."""
    return [name for name, dtype in schema.items() if isinstance(dtype, pl.String | pl.Categorical | pl.Enum)]


def read(path: Path) -> tuple[pl.DataFrame, dict[bytes, bytes]]:
    """The table in ``path`` and its key-value metadata; a page whose checksum fails raises ``OSError``."""
    table = pq.read_table(path, page_checksum_verification=True)
    metadata = dict(table.schema.metadata or {})
    df = pl.from_arrow(table)
    assert isinstance(df, pl.DataFrame)
    return df, metadata
