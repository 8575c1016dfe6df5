"""A content-addressed store of stage outputs: Parquet tables plus the files a stage wrote.

Layout under the cache folder::

    objects/ab/abcdef.../manifest.json    written last: an entry exists iff its manifest does
                          <output>.parquet
                          <output>.parts/part-000000.parquet ...  a partitioned output: the
                                          parts its workers wrote, renamed in, listed in order
                                          in the manifest (format 3)
                          files/...       files listed by the tables' file columns
    tmp/<key>.<pid>.<token>/              staging folders, renamed into objects/ when complete
    locks/<key>.lock                      one writer per key at a time
    quarantine/<key>.<time>.<id>/         damaged entries, moved aside (never deleted) with
                                          QUARANTINE.json saying what was wrong
    codehash.json                         what parsing each stage's source gave (a memo of the
                                          code hashes in keys, ``pipeline/codehash.py``): only speed

The manifest lists every file of the entry with its size and content hash
and carries a digest of itself (``pipeline/integrity.py``); :meth:`Cache.verify`
checks an entry against it and :meth:`Cache.quarantine` moves a damaged one
aside, so that the key is free to be built again.

An entry is built in ``tmp/`` and moved into place with one ``rename``, so a
run killed at any moment never leaves an entry a later run trusts, and two
runs at once never see each other's half-written files. The second of two
concurrent writers of the same key waits on the key's lock, then finds the
entry and reuses it.

The cache removes only what it created. Its folder carries a ``CACHEDIR.TAG``
(the cache directory tag standard, which backup tools also honour), written
when the folder is first used; a folder that exists, is not empty and is
neither tagged nor laid out as a cache of an earlier version is refused
(:class:`NotACache`), so ``cache:`` naming a user's folder, or ``/``, deletes
nothing. Housekeeping removes only ``tmp/`` folders whose names the cache
gives (a key or a fixed prefix, the writer's pid and a random token).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import shutil
import time
import uuid
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline import integrity
from pipeline.errors import DataError, PipeError
from pipeline.processes import pid_alive

if TYPE_CHECKING:
    import polars as pl

    from pipeline.table import Table

# polars, pyarrow and the Table type are imported where tables are read or written: the history
# (`pipe runs`) and `pipe cache ls` use this module without reading a table

META_KEY = "narmax_pipe"
TAG = "CACHEDIR.TAG"
TAG_SIGNATURE = "Signature: 8a477f597d28d172789f06886806bc55"  # https://bford.info/cachedir/
TAG_TEXT = (f"{TAG_SIGNATURE}\n# This file is a cache directory tag created by narmax-pipe.\n"
            "# For information about cache directory tags, see https://bford.info/cachedir/\n")
# the top-level names of a cache written before the tag existed (history.sqlite and its journals)
LAYOUT = frozenset({"objects", "tmp", "locks", "quarantine", "warm"})  # warm/: pipeline/warm.py's records
CODE_MEMO = "codehash.json"  # written only into a tagged cache, beside its entries
# tmp/ folders the cache (and the Dask probe) create: a key or a fixed prefix, a pid, a token
STAGED = re.compile(r"(?:(?:scratch\.)?[0-9a-f]{16,64}|(?:trash|replaced)\.[0-9a-f]{16,64}|dask-probe)"
                    r"\.(?P<pid>\d+)\.[0-9a-f]{8}")
#: the layout new entries are written in, recorded in their manifests (3: partitioned outputs kept
#: as their parts, ``<output>.parts/``); entries of format 2 (one file per output) are read as before
CACHE_FORMAT = "3"
ROW_GROUP_BYTES = 4 << 20  # about this many bytes per Parquet row group of a stored table


def row_group_rows(schema: Mapping[str, pl.DataType]) -> int:
    """Rows per row group for a table of this schema: about ``ROW_GROUP_BYTES``, 1,024 to 65,536.

    Small groups keep streaming writes (``sink_parquet`` buffers a group) and slice reads (a
    partition decodes the groups it touches) in bounded memory: a group of 16,384 laser scans
    of 682 beams is 45 MB, and writing 35,000 scans that way peaked at 270 MB against 110 MB
    with groups of 1,536 (bench/bench_scale.py), flat as the table grows.
    """
    width = sum(_row_bytes(dtype) for dtype in schema.values())
    return int(min(65_536, max(1_024, ROW_GROUP_BYTES // max(width, 1))))


def _row_bytes(dtype: pl.DataType) -> int:
    import polars as pl

    if isinstance(dtype, pl.Array):
        return dtype.size * _row_bytes(dtype.inner)
    if isinstance(dtype, pl.List):
        return 16 * _row_bytes(dtype.inner)  # unknown length: a guess
    if isinstance(dtype, pl.Struct):
        return sum(_row_bytes(f.dtype) for f in dtype.fields)
    if dtype in (pl.String, pl.Binary, pl.Categorical, pl.Object):
        return 32
    return 8


@dataclass
class Staging:
    """A half-built cache entry: the stage writes files into ``files_dir``."""

    key: str
    dir: Path
    files_dir: Path
    scratch_dir: Path


@dataclass(frozen=True)
class Entry:
    key: str
    dir: Path
    manifest: dict[str, Any]

    @property
    def size(self) -> int:
        return sum(p.stat().st_size for p in self.dir.rglob("*") if p.is_file())


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class Cache:
    def __init__(self, root: Path):
        self.root = Path(root)

    # -- layout -----------------------------------------------------------
    def entry_dir(self, key: str) -> Path:
        return self.root / "objects" / key[:2] / key

    def has(self, key: str) -> bool:
        """Whether entry ``key`` has a manifest (an unreadable one counts: it is then found damaged)."""
        return _exists(self.entry_dir(key) / "manifest.json")

    def present(self, key: str) -> bool:
        """Whether entry ``key``'s folder exists, with or without a manifest.

        Commits rename a complete folder into place, so a folder without a
        manifest is damage (a deleted manifest), never a half-written entry:
        runs treat it as a damaged hit, not as a miss to overwrite silently.
        """
        return _exists(self.entry_dir(key))

    def entry(self, key: str) -> Entry:
        d = self.entry_dir(key)
        try:
            manifest = json.loads((d / "manifest.json").read_text())
        except (OSError, ValueError) as exc:
            raise DataError(f"cache entry is unreadable: {exc}", source=str(d)) from exc
        if not isinstance(manifest, dict) or manifest.get("key") != key:
            raise DamagedEntry(self, key, [key_problem(manifest)])
        return Entry(key, d, manifest)

    # -- the cache folder itself -------------------------------------------
    def is_cache(self) -> bool:
        """Whether the folder is missing, empty, tagged, or laid out as an untagged older cache."""
        try:
            names = {p.name for p in self.root.iterdir()}
        except FileNotFoundError:
            return True
        except NotADirectoryError:
            return False
        except OSError as exc:
            raise CacheAccessError(self.root, "read", exc) from exc
        # a tag being written by another run that is claiming the same new folder right now
        names = {n for n in names if not n.startswith(f".{TAG}.")}
        if not names:
            return True
        if TAG in names:
            with contextlib.suppress(OSError):
                return (self.root / TAG).read_text(errors="replace").startswith(TAG_SIGNATURE)
            return False
        # an untagged cache of an earlier version holds cache folders; a folder holding only a
        # history.sqlite is a user's database, which a run would switch to WAL and write into
        return bool(names & LAYOUT) and all(n in LAYOUT or n.startswith("history.sqlite") for n in names)

    def check_root(self) -> None:
        """Raise :class:`NotACache` unless the folder may be used (and cleaned) as a cache."""
        if not self.is_cache():
            raise NotACache(self.root)

    def claim(self) -> None:
        """Create the folder if needed and tag it as a cache (refused for a folder that is not one)."""
        self.check_root()
        tag = self.root / TAG
        if not tag.is_file():
            tmp = self.root / f".{TAG}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
            try:
                self.root.mkdir(parents=True, exist_ok=True)
                tmp.write_text(TAG_TEXT)
                os.replace(tmp, tag)
            except OSError as exc:
                if not (self.root.is_dir() and _read_only(exc)):
                    raise CacheAccessError(self.root, "write", exc) from exc
                # an untagged older cache on a read-only disk is still read; whatever writes fails clearly

    def entries(self) -> Iterator[Entry]:
        """Every entry with a readable manifest, by key (:meth:`unlisted` names the folders skipped)."""
        for key in self.entry_keys():
            if (self.entry_dir(key) / "manifest.json").is_file():
                with contextlib.suppress(DataError):
                    yield self.entry(key)

    def unlisted(self) -> list[tuple[str, str]]:
        """The folders of ``objects/`` that cannot be listed (``chmod 000``): ``(folder, problem)`` pairs.

        Their entries are missing from :meth:`entry_keys` and :meth:`entries`, so ``pipe cache
        ls`` and ``verify`` report these instead of counting nothing (issue 29, weak 4).
        """
        return self._listing()[1]

    def _listing(self) -> tuple[list[str], list[tuple[str, str]]]:
        objects = self.root / "objects"
        keys: list[str] = []
        problems: list[tuple[str, str]] = []
        try:
            with os.scandir(objects) as it:
                prefixes = sorted(e.name for e in it if e.is_dir())
        except (FileNotFoundError, NotADirectoryError):
            return [], []
        except OSError as exc:
            return [], [("objects", f"cannot be listed ({exc.strerror or exc})")]
        for prefix in prefixes:
            try:
                with os.scandir(objects / prefix) as it:
                    keys += [e.name for e in it if e.is_dir()]
            except OSError as exc:
                problems.append((f"objects/{prefix}", f"cannot be listed ({exc.strerror or exc}): "
                                 "its entries cannot be read, checked or removed; fix its permissions"))
        return sorted(keys), problems

    @contextlib.contextmanager
    def lock(self, key: str, *, reading: bool = False) -> Iterator[None]:
        """Hold the writer lock of ``key`` (blocks while another process builds it).

        A lock that cannot be opened (a read-only cache, a ``chmod 000`` lock file or
        ``locks/``) is a :class:`CacheAccessError` naming it; with ``reading`` (checking a
        cache hit, which writes nothing unless the entry is damaged) the block runs
        unlocked instead, so a read-only cache still serves its entries.
        """
        path = self.root / "locks" / f"{key}.lock"
        try:
            self.claim()
            path.parent.mkdir(parents=True, exist_ok=True)
            fh = open(path, "a+")  # noqa: SIM115 - closed below, after the block
        except OSError as exc:
            if not reading:
                raise CacheAccessError(path, "open", exc) from exc
            fh = None
        if fh is None:
            yield
            return
        with fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    # -- writing ----------------------------------------------------------
    def begin(self, key: str) -> Staging:
        self.claim()
        self.clean_stale()
        tmp = self.root / "tmp" / f"{key}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
        files = tmp / "files"
        scratch = self.root / "tmp" / f"scratch.{tmp.name}"
        try:
            files.mkdir(parents=True)
            scratch.mkdir(parents=True)
        except OSError as exc:
            raise CacheAccessError(self.root / "tmp", "write into", exc) from exc
        return Staging(key, tmp, files, scratch)

    def abort(self, staging: Staging) -> None:
        shutil.rmtree(staging.dir, ignore_errors=True)
        shutil.rmtree(staging.scratch_dir, ignore_errors=True)

    def commit(self, staging: Staging, outputs: Mapping[str, Table], manifest: dict[str, Any], *,
               replace: bool = False) -> Entry:
        """Write the outputs into the staging folder, then move it into place atomically.

        ``replace`` (a forced rerun) swaps out an existing entry of the key; without it
        an existing entry wins (another run finished the same key first).
        """
        rows: dict[str, int] = {}
        parts: dict[str, dict[str, Any]] = {}
        for name, table in outputs.items():
            moved = self._move_parts(staging, name, table) if table.parts and not table.files else None
            if moved is None:
                rows[name] = self._write_table(staging, name, table)
            else:
                rows[name], parts[name] = moved
        shutil.rmtree(staging.scratch_dir, ignore_errors=True)
        if not any(staging.files_dir.iterdir()):
            staging.files_dir.rmdir()
        manifest = {**manifest, "key": staging.key, "format": CACHE_FORMAT, "rows": rows, "outputs": list(outputs),
                    **({"parts": parts} if parts else {}), "created": time.time()}
        manifest = integrity.seal(manifest, staging.dir)
        with open(staging.dir / "manifest.json", "w") as fh:
            json.dump(manifest, fh, indent=1, sort_keys=True, default=str)
            fh.flush()
            os.fsync(fh.fileno())
        _fsync_dir(staging.dir)
        final = self.entry_dir(staging.key)
        try:
            final.parent.mkdir(parents=True, exist_ok=True)
            self._move_in(staging, final, replace)
            _fsync_dir(final.parent)
        except OSError as exc:
            raise DataError(f"cannot store cache {self.describe(staging.key)}: {exc}", source=str(final)) from exc
        return self.entry(staging.key)

    def _move_in(self, staging: Staging, final: Path, replace: bool) -> None:
        """Rename the staging folder to ``final``; an existing entry is replaced only if ``replace``.

        Replacing renames the old entry aside first, then the new one in, then
        removes the old one: readers see the old entry, nothing, or the new one.
        Without ``replace`` an existing entry was written by a concurrent run
        of the same key (same content): it is kept and ours dropped.
        """
        try:
            os.rename(staging.dir, final)
            return
        except OSError:
            if not self.present(staging.key):
                raise
        if not replace:
            self.abort(staging)
            return
        aside = self.root / "tmp" / f"replaced.{staging.key}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
        os.rename(final, aside)
        os.rename(staging.dir, final)
        shutil.rmtree(aside, ignore_errors=True)

    @staticmethod
    def _move_parts(staging: Staging, name: str, table: Table) -> tuple[int, dict[str, Any]] | None:
        """Rename the Parquet parts ``table`` scans into ``<entry>/<name>.parts/``: its rows and manifest record.

        No byte is copied: each part (written by a worker into the stage's scratch folder, inside
        the cache) is renamed into the staging entry. None when a part is elsewhere (another
        filesystem): the table is then written whole, as any other.
        """
        import pyarrow.parquet as pq

        folder = staging.dir / f"{name}.parts"
        folder.mkdir()
        names, rows = [], 0
        try:
            for i, part in enumerate(table.parts):
                target = folder / f"part-{i:06d}.parquet"
                os.rename(part, target)
                rows += pq.read_metadata(target).num_rows
                names.append(target.name)
        except OSError:
            shutil.rmtree(folder, ignore_errors=True)
            return None
        meta = json.loads(json.dumps(dict(table.meta), default=str))
        return rows, {"files": names, "meta": meta}

    def _write_table(self, staging: Staging, name: str, table: Table) -> int:
        import polars as pl

        from pipeline import parquet

        df = table.df
        files_prefix = str(staging.files_dir.resolve()) + os.sep
        for col in table.files:
            df = df.with_columns(pl.col(col).cast(pl.String).str.strip_prefix(files_prefix).alias(col))
        meta = json.dumps({"meta": dict(table.meta), "files": list(table.files)}, default=str)
        target = staging.dir / f"{name}.parquet"
        if isinstance(df, pl.DataFrame) and table.files:
            self._check_files(df, table.files, staging, name)
        # bounded row groups: streaming writes and slice reads hold a group, not a table
        schema = df.collect_schema() if isinstance(df, pl.LazyFrame) else df.schema
        return parquet.write(df, target, {META_KEY: meta}, row_group_size=row_group_rows(schema))

    @staticmethod
    def _check_files(df: pl.DataFrame, columns: tuple[str, ...], staging: Staging, name: str) -> None:
        for col in columns:
            for value in df.get_column(col).drop_nulls():
                if os.path.isabs(value) or not (staging.files_dir / value).exists():
                    raise DataError(
                        f"output {name!r} column {col!r} lists {value!r}, which is not a file the stage "
                        "wrote into ctx.files_dir",
                        source=name,
                    )

    # -- reading ----------------------------------------------------------
    def scan(self, key: str, output: str, *, verify: bool = True) -> Table:
        """A stored output as a lazy table (nothing read but the Parquet footer, after the hash check)."""
        import polars as pl

        from pipeline.table import Table

        d = self.entry_dir(key)
        paths, meta, files = self._stored(key, output, verify)
        lf = pl.scan_parquet(paths)
        base = str((d / "files").resolve()) + os.sep
        if files:
            lf = lf.with_columns((pl.lit(base) + pl.col(col)).alias(col) for col in files)
        return Table(lf, meta, files)

    def load(self, key: str, output: str, *, verify: bool = True) -> Table:
        """One output of an entry; ``verify`` checks the file's content hash first.

        A damaged file raises :class:`DamagedEntry` (a ``DataError``) naming the
        entry, its stage and the file. The runner passes ``verify=False`` for
        entries it verified or wrote during the same run. The Parquet page
        checksums are not checked again here: the content hash covers every
        byte they cover, and pyarrow's checked read costs 2.6x polars' read
        (``bench/bench_cache.py``); they protect copies taken out of the cache.
        """
        import polars as pl

        from pipeline.table import Table

        d = self.entry_dir(key)
        paths, meta, files = self._stored(key, output, verify)
        try:
            df = pl.read_parquet(paths)
        except Exception as exc:
            raise DataError(f"failed while loading cached output {output!r}: {exc}", source=str(paths[0])) from exc
        base = str((d / "files").resolve()) + os.sep
        for col in files:
            df = df.with_columns((pl.lit(base) + pl.col(col)).alias(col))
        return Table(df, meta, files)

    def _stored(self, key: str, output: str, verify: bool) -> tuple[list[Path], dict[str, Any], tuple[str, ...]]:
        """The files holding ``output`` of entry ``key`` (one, or its parts in order), its meta and file columns.

        Format 3 keeps a partitioned output as the parts its workers wrote, listed in the
        manifest (``parts``) with its meta; format 2 entries, and every other output, hold one
        ``<output>.parquet`` whose key-value metadata carries the meta. ``verify`` checks the
        content hash of every file read first.
        """
        import pyarrow.parquet as pq

        d = self.entry_dir(key)
        folder = d / f"{output}.parts"
        if os.path.isdir(folder):
            if verify:
                self._check(key, lambda rel: rel.startswith(f"{folder.name}/"))
            record = self.entry(key).manifest.get("parts", {}).get(output)
            if not isinstance(record, dict) or not record.get("files"):
                raise DamagedEntry(self, key, [(integrity.MANIFEST, f"lists no parts of output {output!r}")])
            return [folder / name for name in record["files"]], dict(record.get("meta") or {}), ()
        path = d / f"{output}.parquet"
        if verify:
            self._check(key, lambda rel: rel == path.name)
        try:
            kv = pq.read_metadata(path).metadata or {}
        except Exception as exc:
            raise DataError(f"failed while loading cached output {output!r}: {exc}", source=str(path)) from exc
        extra = json.loads(kv.get(META_KEY.encode(), b"{}"))
        return [path], extra.get("meta", {}), tuple(extra.get("files", ()))

    # -- integrity --------------------------------------------------------
    def _check(self, key: str, only: Callable[[str], bool]) -> None:
        """Raise :class:`DamagedEntry` if a file of entry ``key`` that ``only`` accepts does not match its hash."""
        problems = self.verify(key, only=only)
        if problems:
            raise DamagedEntry(self, key, problems)

    def verify(self, key: str, only: Callable[[str], bool] | None = None) -> list[tuple[str, str]]:
        """The damage of entry ``key`` as ``(file, problem)`` pairs; empty when it is intact.

        ``only`` limits the hashing to the files (relative paths) it accepts.
        """
        d = self.entry_dir(key)
        try:
            manifest = json.loads((d / integrity.MANIFEST).read_text())
        except (OSError, ValueError) as exc:
            return [(integrity.MANIFEST, f"unreadable ({exc.__class__.__name__}: {exc})")]
        problems = integrity.check(d, manifest, only=only)
        if not problems and (not isinstance(manifest, dict) or manifest.get("key") != key):
            problems = [key_problem(manifest)]
        return problems

    def entry_keys(self) -> list[str]:
        """Every entry folder's key, readable manifest or not (for ``pipe cache verify``)."""
        return self._listing()[0]

    def describe(self, key: str) -> str:
        """``entry 3fa2c1d0e9ab (stage features, door.features)``, or less when the manifest is unreadable."""
        try:
            m = json.loads((self.entry_dir(key) / "manifest.json").read_text())
            return f"entry {key[:12]} (stage {m.get('stage_id')}, {m.get('type')})"
        except (OSError, ValueError, AttributeError):
            return f"entry {key[:12]}"

    def quarantine(self, key: str, problems: list[tuple[str, str]]) -> Path | None:
        """Move entry ``key`` to ``quarantine/`` with a note of its problems; None if it was gone.

        One ``rename``, so readers see the entry or nothing; the next run builds
        the key again. Nothing is deleted: the folder stays for inspection
        until a user removes it (no command does).
        """
        d = self.entry_dir(key)
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        target = self.root / "quarantine" / f"{key}.{stamp}.{uuid.uuid4().hex[:6]}"
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.rename(d, target)
        except FileNotFoundError:
            return None  # another run moved it first
        except OSError as exc:
            raise DataError(f"cache {self.describe(key)} is damaged and cannot be moved to quarantine ({exc}); "
                            "fix its permissions or remove the folder", source=str(d)) from exc
        note = {"key": key, "when": stamp, "problems": [{"file": f, "problem": p} for f, p in problems]}
        with contextlib.suppress(OSError):
            (target / "QUARANTINE.json").write_text(json.dumps(note, indent=1))
        return target

    # -- housekeeping -----------------------------------------------------
    def clean_stale(self, older_than: float = 0.0) -> int:
        """Remove the staging folders of processes that no longer run; the number removed.

        Only folders with the names the cache gives (``STAGED``) are touched, and
        only in a folder that is a cache. Each is first renamed to a name of this
        process, so concurrent cleaners never remove the same folder twice (the
        loser of the rename skips it).
        """
        tmp = self.root / "tmp"
        if not tmp.is_dir():
            return 0
        self.check_root()
        removed = 0
        try:
            children = list(tmp.iterdir())
        except OSError as exc:
            raise CacheAccessError(tmp, "read", exc) from exc
        for child in children:
            match = STAGED.fullmatch(child.name)
            if match is None:
                continue
            pid = int(match["pid"])
            if pid == os.getpid() or pid_alive(pid):
                continue
            try:
                if time.time() - child.stat().st_mtime < older_than:
                    continue
                claimed = tmp / f"trash.{uuid.uuid4().hex}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
                os.rename(child, claimed)
            except FileNotFoundError:
                continue  # another cleaner took it first
            if claimed.is_dir() and not claimed.is_symlink():
                shutil.rmtree(claimed, ignore_errors=True)
            else:  # a Dask probe file, or a link: the name is removed, never what it points to
                claimed.unlink(missing_ok=True)
            removed += 1
        return removed

    def remove(self, key: str) -> None:
        d = self.entry_dir(key)
        if d.exists():
            trash = self.root / "tmp" / f"trash.{key}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
            trash.parent.mkdir(parents=True, exist_ok=True)
            os.rename(d, trash)  # atomic: readers see the entry or nothing
            shutil.rmtree(trash, ignore_errors=True)


class DamagedEntry(DataError):
    """A cache entry whose files or manifest do not match what was written."""

    def __init__(self, cache: Cache, key: str, problems: list[tuple[str, str]]):
        self.key = key
        self.problems = problems
        self.description = cache.describe(key)
        super().__init__(damage_message(self.description, problems), source=str(cache.entry_dir(key)))


class CacheAccessError(DataError):
    """A folder or file of the cache that the cache may not read or write (permissions, a read-only disk)."""

    def __init__(self, path: Path, action: str, exc: OSError):
        why = exc.strerror or str(exc)
        hint = ("the cache is on a read-only disk: runs that are fully cached still work"
                if exc.errno == errno.EROFS else
                "fix its permissions (a cache made read-only on purpose serves only runs that are fully cached)")
        super().__init__(f"cannot {action} the cache's {path} ({why}); {hint}", source=str(path))


def _read_only(exc: OSError) -> bool:
    return exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM)


class NotACache(PipeError):
    """A cache folder that exists, is not empty and was not created by the cache."""

    def __init__(self, root: Path):
        super().__init__(f"cache folder {root} exists, is not empty and is not a narmax-pipe cache (no {TAG}); "
                         "name an empty or new folder for `cache:` (or --cache): the cache never writes "
                         "into, or cleans, a folder it did not create")


def key_problem(manifest: Any) -> tuple[str, str]:
    """The problem of a manifest that belongs to another entry (folders moved or swapped)."""
    other = manifest.get("key") if isinstance(manifest, dict) else None
    return (integrity.MANIFEST, f"belongs to entry {str(other)[:12]}, not to this folder (moved or swapped)")


def _exists(path: Path) -> bool:
    """``path`` exists; a path we may not look at counts as existing (it is then found unreadable)."""
    try:
        os.stat(path)
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def damage_message(description: str, problems: list[tuple[str, str]]) -> str:
    """``cache entry 3fa2c1d0e9ab (stage features, door.features) is damaged: file x.parquet is missing``."""
    return f"cache {description} is damaged: " + "; ".join(f"file {f} {p}" for f, p in problems)
    return True
