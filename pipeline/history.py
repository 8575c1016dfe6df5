"""Run history: one record per ``pipe run``, kept beside the cache in an SQLite file.

Why SQLite (the standard library's ``sqlite3``) and not Parquet parts: a run
is written twice (a ``running`` row when it starts, its outcome when it ends)
and read by id, by pipeline and newest first; concurrent runs on one cache
append at once. SQLite gives atomic transactions, a lock with a timeout and
indexed reads for free, where Parquet parts would need a part per write, a
compaction step and our own locking. WAL mode lets the web view read while a
run writes.

A run killed before it could record its end (SIGKILL, a power cut) stays
``running`` in the file; readers report it as ``interrupted`` once its process
is gone (same host, pid no longer alive) and write that back.

The history is a record, never a precondition: a run whose history cannot be
written (full disk, read-only folder) completes and says so in its warnings,
and a damaged file (random bytes, a corrupt page) is moved aside to
``history.sqlite.damaged-<time>-<token>`` and a new one started. Readers
(``pipe runs``, the web view) never move anything: they raise
:class:`HistoryError`, which names the file and what the next run will do.

A file SQLite still reads can hold rows that do not parse (a flipped byte turns
``{"runs.seed": 2}`` into ``{"runs.seed": 2]``, a pid into ``'abc'``):
``pipeline.history_rows`` judges each row. Readers skip such a row with a warning
(:attr:`History.problems`); every run heals the file (:meth:`History.heal`, in a thread
while its stages compute, joined before its end is recorded): it keeps a copy as
``history.sqlite.damaged-<time>-<token>`` and removes the rows that do not parse, in one
transaction under SQLite's write lock, so a run writing at the same time loses nothing
(renaming a rebuilt file over the old one would drop its writes).
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import socket
import sqlite3
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.errors import PipeError
from pipeline.history_rows import (
    SUSPECT_RUNS,
    SUSPECT_STAGES,
    BadRow,
    add_functions,
    decode_text,
    row_label,
    run_fields,
    stage_fields,
)
from pipeline.processes import pid_alive

HISTORY_FILE = "history.sqlite"
# SQLite's result codes for a file that is not (or no longer) a database; every other error
# (I/O, full disk, read-only, locked past the timeout) leaves the file as it is
DAMAGE_CODES = frozenset({"SQLITE_CORRUPT", "SQLITE_NOTADB"})
MAX_RUN_ID = 64  # run ids have 20 characters; a longer one is not a run id (and never reaches SQLite)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY,
    pipeline TEXT NOT NULL,
    config TEXT NOT NULL,
    config_hash TEXT NOT NULL,
    overrides TEXT NOT NULL,
    git_rev TEXT,
    started REAL NOT NULL,
    finished REAL,
    status TEXT NOT NULL,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    seconds REAL,
    error TEXT
);
CREATE INDEX IF NOT EXISTS runs_by_pipeline ON runs (pipeline, started);
CREATE TABLE IF NOT EXISTS stages (
    run_id TEXT NOT NULL REFERENCES runs (id),
    position INTEGER NOT NULL,
    stage_id TEXT NOT NULL,
    type TEXT NOT NULL,
    status TEXT NOT NULL,
    seconds REAL,
    key TEXT,
    rows TEXT NOT NULL,
    metrics TEXT NOT NULL,
    warnings TEXT NOT NULL,
    error TEXT,
    PRIMARY KEY (run_id, position)
);
"""


class HistoryError(PipeError):
    """The run history cannot be read: the file is damaged or unreadable (the message names it)."""


def is_damage(exc: BaseException) -> bool:
    """True when ``exc`` says the file is not a database or is corrupt (not for I/O or lock errors)."""
    name = getattr(exc, "sqlite_errorname", "") or ""  # extended codes too: SQLITE_CORRUPT_INDEX
    if name:
        return any(name == code or name.startswith(code + "_") for code in DAMAGE_CODES)
    return "file is not a database" in str(exc) or "malformed" in str(exc)


@dataclass
class RunRecord:
    """One run as stored: who, what, when, how it ended, and its stages."""

    id: str
    pipeline: str
    config: str
    config_hash: str
    overrides: dict[str, Any]
    git_rev: str | None
    started: float
    finished: float | None
    status: str  # running | ok | failed | interrupted
    host: str
    pid: int
    seconds: float | None
    error: str | None
    stages: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def new_run_id(now: float | None = None) -> str:
    """Sortable and readable: UTC start time plus 4 random hex digits (``20261215-132701-a3f9``)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime(now if now is not None else time.time()))
    return f"{stamp}-{secrets.token_hex(2)}"


def config_digest(path: Path) -> str:
    """A hash of the config file's bytes (empty when it cannot be read)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    except OSError:
        return ""


def git_revision(folder: Path) -> str | None:
    """The git commit of ``folder``'s work tree (``+dirty`` when it has changes); None outside git."""
    try:
        rev = subprocess.run(["git", "-C", str(folder), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(folder), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{rev[:12]}+dirty" if dirty else rev[:12]


class History:
    """The run history of one cache folder (``<cache>/history.sqlite``).

    Writing (``begin``, ``finish``) never raises for the file's sake: problems
    go to :attr:`problems`, which the runner reports as the run's warnings. Readers
    add the rows they skipped there too (``pipe runs`` and the web view show them).
    """

    def __init__(self, cache_dir: Path):
        self.path = Path(cache_dir) / HISTORY_FILE
        self.problems: list[str] = []
        self._begun: dict[str, tuple[Any, ...]] = {}  # run id -> its begin row, to record it late if need be
        self._healing: threading.Thread | None = None

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        con = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        try:
            _prepare(con)
            yield con
        finally:
            con.close()

    def _warn(self, message: str) -> None:
        if message not in self.problems:
            self.problems.append(message)

    def _write(self, action: str, write: Callable[[sqlite3.Connection], Any]) -> Any:
        """``write(con)`` in a transaction; a damaged file is set aside once and the write retried on a new one.

        Any other failure (full disk, read-only folder, a lock held past the timeout) is a warning:
        the run goes on without its record. Returns ``write``'s result, or None when it failed.
        """
        for attempt in range(2):
            identity = _identity(self.path)
            try:
                with self._connect() as con:
                    return write(con)
            except (sqlite3.Error, OSError) as exc:
                if attempt == 0 and isinstance(exc, sqlite3.DatabaseError) and is_damage(exc):
                    aside = self._set_aside(identity)
                    kept = self._salvage(aside) if aside else 0
                    self._warn(f"the run history {self.path} was damaged ({exc}); "
                               + (f"moved it to {aside.name} and started a new one" if aside else
                                  "another run already replaced it")
                               + (f" with the {kept} run(s) still readable in it" if kept else ""))
                    continue
                self._warn(f"the run history {self.path} could not be written ({type(exc).__name__}: {exc}); "
                           f"{action} is not recorded")
                return None
        return None

    def _set_aside(self, identity: tuple[int, int] | None) -> Path | None:
        """Rename the damaged file (and its WAL and shared-memory files) aside; None if it was already replaced.

        ``identity`` is the file's (device, inode) when it was found damaged: a file with another
        identity is a new history another run started meanwhile, and stays.
        """
        if identity is None or _identity(self.path) != identity:
            return None
        aside = self._aside_name()
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return None
        for suffix in ("-wal", "-shm"):
            side = Path(f"{self.path}{suffix}")
            with suppress(FileNotFoundError):
                os.rename(side, f"{aside}{suffix}")
        return aside

    def _salvage(self, aside: Path) -> int:
        """Copy the runs (and their stages) still readable and parsing in the damaged file ``aside``
        into a new history; the number of runs copied (0 when nothing could be read).

        A damaged page hides the rows on it and, in a table scan, those after it: each table is
        read from both ends, so only the rows between the first and the last damage are lost.
        """
        try:
            src = sqlite3.connect(f"{aside.resolve().as_uri()}?mode=ro", uri=True, timeout=5.0)
        except sqlite3.Error:
            return 0
        try:
            src.row_factory = sqlite3.Row
            src.text_factory = decode_text
            runs = {}
            for row in _readable(src, "runs"):
                with suppress(BadRow):
                    runs[row["id"]] = (row, run_fields(row))
            stages = []
            for row in _readable(src, "stages"):
                with suppress(BadRow):
                    stage_fields(row)
                    if row["run_id"] in runs:
                        stages.append(row)
        finally:
            src.close()
        if not runs:
            return 0
        try:
            with self._connect() as con:
                con.execute("BEGIN IMMEDIATE")
                for table, rows in (("runs", [r for r, _ in runs.values()]), ("stages", stages)):
                    for row in rows:
                        names = [k for k in row.keys() if k != "rowid"]  # noqa: SIM118 - a Row iterates values
                        con.execute(f"INSERT OR IGNORE INTO {table} ({', '.join(names)}) VALUES "
                                    f"({', '.join('?' * len(names))})", [row[k] for k in names])
                con.execute("COMMIT")
        except (sqlite3.Error, OSError):
            return 0
        return len(runs)

    def _aside_name(self) -> Path:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        return self.path.with_name(f"{HISTORY_FILE}.damaged-{stamp}-{secrets.token_hex(3)}")

    def heal(self, con: sqlite3.Connection) -> int:
        """Remove the rows that do not parse, after keeping a copy of the whole file; the count removed.

        The copy (``VACUUM INTO``) is made first, then the rows are found again and removed in one
        write transaction: a second run healing at once finds none left and drops its copy. A run
        row's stages go with it. Cheap when nothing is wrong: SQLite's own scan of two filters.

        It first has SQLite check the file's structure (``PRAGMA quick_check``): damage where no
        read of ours goes (a page of an index) is raised as damage too, so that the file is set
        aside and its readable rows salvaged, rather than failing ``pipe runs`` on every call.
        """
        verdict = [row[0] for row in con.execute("PRAGMA quick_check(3)")]
        if verdict != ["ok"]:
            raise sqlite3.DatabaseError(f"database disk image is malformed ({'; '.join(verdict)[:200]})")
        if not _bad_rows(con):
            return 0
        aside = self._aside_name()
        partial = aside.with_name(aside.name + ".partial")  # a run killed while copying leaves no half copy named as one
        con.execute("VACUUM INTO ?", (str(partial),))
        os.rename(partial, aside)
        con.execute("BEGIN IMMEDIATE")
        try:
            bad = _bad_rows(con)
            for table, rowid, _, run_id in bad:
                con.execute(f"DELETE FROM {table} WHERE rowid = ?", (rowid,))
                if table == "runs" and run_id is not None:
                    con.execute("DELETE FROM stages WHERE run_id = ?", (run_id,))
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            aside.unlink(missing_ok=True)
            raise
        if not bad:
            aside.unlink(missing_ok=True)
            return 0
        shown = "; ".join(why for _, _, why, _ in bad[:3]) + (f"; and {len(bad) - 3} more" if len(bad) > 3 else "")
        self._warn(f"the run history {self.path} had {len(bad)} row(s) that do not parse ({shown}); "
                   f"kept a copy of it as {aside.name} and removed them")
        return len(bad)

    def _try_heal(self, con: sqlite3.Connection) -> None:
        """:meth:`heal`, whose failure (full disk, lock timeout) is a warning; damage goes up to be set aside."""
        try:
            self.heal(con)
        except sqlite3.Error as exc:
            if isinstance(exc, sqlite3.DatabaseError) and is_damage(exc):
                raise
            self._warn(f"the run history {self.path} has rows that do not parse and could not be repaired "
                       f"({type(exc).__name__}: {exc})")

    # -- writing ------------------------------------------------------------
    def begin(self, *, pipeline: str, config: Path, overrides: Mapping[str, Any] | None = None,
              project: Path | None = None, run_id: str | None = None) -> str:
        """Record a run as ``running``; returns its id (also when the history could not be written)."""
        started = time.time()
        rest = (pipeline, str(config), config_digest(config), json.dumps(dict(overrides or {}), default=str),
                git_revision(project) if project is not None else None, started, "running",
                socket.gethostname(), os.getpid())

        def insert(con: sqlite3.Connection) -> str:
            for attempt in range(20):  # ids are random within a second: retry the rare collision
                rid = run_id if (run_id and attempt == 0) else new_run_id(started)
                try:
                    con.execute("INSERT INTO runs (id, pipeline, config, config_hash, overrides, git_rev, started, "
                                "status, host, pid) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", (rid, *rest))
                    return rid
                except sqlite3.IntegrityError:
                    continue
            raise sqlite3.OperationalError("could not find a free run id")

        recorded = self._write("this run", insert)
        rid = recorded or run_id or new_run_id(started)
        self._begun[rid] = rest
        if recorded:  # the check for rows that do not parse scans the whole file: while the run computes
            self._healing = threading.Thread(target=self._write, args=("the repair of the history", self._try_heal),
                                             name="history-heal", daemon=True)
            self._healing.start()
        return rid

    def finish(self, run_id: str, summary: Mapping[str, Any], status: str | None = None) -> None:
        """Record how a run ended: its status, seconds, error and every stage's result.

        A run whose start could not be recorded (or whose file was set aside since) is recorded whole here.
        """
        status = status or ("ok" if summary.get("ok") else "failed")
        stages = [
            (run_id, i, s.get("id", ""), s.get("type", ""), s.get("status", ""), s.get("seconds"), s.get("key"),
             json.dumps({k: v.get("rows") for k, v in (s.get("outputs") or {}).items()}),
             json.dumps(s.get("metrics") or {}, default=str), json.dumps(s.get("warnings") or []), s.get("error"))
            for i, s in enumerate(summary.get("stages") or [])
        ]
        begun = self._begun.get(run_id)
        if self._healing is not None:  # its warnings belong to this run's summary
            self._healing.join()
            self._healing = None

        def update(con: sqlite3.Connection) -> None:
            con.execute("BEGIN IMMEDIATE")
            if begun is not None:
                con.execute("INSERT OR IGNORE INTO runs (id, pipeline, config, config_hash, overrides, git_rev, "
                            "started, status, host, pid) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", (run_id, *begun))
            con.execute("UPDATE runs SET finished = ?, status = ?, seconds = ?, error = ? WHERE id = ?",
                        (time.time(), status, summary.get("seconds"), summary.get("error"), run_id))
            if summary.get("overrides"):  # the overrides of `pipe run --set`, as the run summary records them
                con.execute("UPDATE runs SET overrides = ? WHERE id = ?",
                            (json.dumps(summary["overrides"], default=str), run_id))
            con.execute("DELETE FROM stages WHERE run_id = ?", (run_id,))
            con.executemany("INSERT INTO stages VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", stages)
            con.execute("COMMIT")

        self._write("the end of this run", update)

    # -- reading ------------------------------------------------------------
    @contextmanager
    def _reading(self) -> Iterator[sqlite3.Connection]:
        """A connection for reading; a damaged or unreadable file is a :class:`HistoryError` naming it."""
        try:
            con = _read_only(self.path)
            try:
                con.row_factory = sqlite3.Row
                con.text_factory = decode_text  # text that is not UTF-8 fails its row, not the query
                yield con
            finally:
                con.close()
        except (sqlite3.Error, OSError) as exc:
            if isinstance(exc, sqlite3.DatabaseError) and is_damage(exc):
                raise HistoryError(f"the run history {self.path} is damaged ({exc}); the next 'pipe run' moves "
                                   "it aside and starts a new one") from None
            raise HistoryError(f"the run history {self.path} cannot be read ({type(exc).__name__}: {exc})") from None

    def runs(self, pipeline: str | None = None, limit: int | None = None) -> list[RunRecord]:
        """Runs, newest first (of one pipeline when named), without their stages."""
        if not self.path.exists():
            return []
        sql = "SELECT rowid, * FROM runs" + (" WHERE pipeline = ?" if pipeline else "") + " ORDER BY started DESC, id DESC"
        if limit:
            sql += f" LIMIT {int(limit)}"
        with self._reading() as con:
            rows = [rec for r in con.execute(sql, (pipeline,) if pipeline else ()) if (rec := self._record(r))]
        return self._settle(rows)

    def get(self, run_id: str) -> RunRecord:
        """One run with its stages; ``run_id`` may be a unique prefix. KeyError if there is none.

        The prefix is compared as text (``substr``), not as a LIKE pattern, so ``%`` and ``_`` match
        only themselves; ids longer than any run id match nothing.
        """
        if not self.path.exists() or not run_id or len(run_id) > MAX_RUN_ID:
            raise KeyError(run_id[:MAX_RUN_ID])
        with self._reading() as con:
            found = list(con.execute("SELECT rowid, * FROM runs WHERE substr(id, 1, ?) = ? ORDER BY id LIMIT 2",
                                     (len(run_id), run_id)))
            if len(found) != 1:
                raise KeyError(run_id if not found else f"{run_id} (ambiguous: several runs)")
            try:
                rec = RunRecord(**run_fields(found[0]))
            except BadRow as exc:
                raise HistoryError(f"the record of run {run_id!r} in {self.path} does not parse ({exc}); the next "
                                   "'pipe run' keeps a copy of the file and removes the record") from None
            rows = con.execute("SELECT rowid, * FROM stages WHERE run_id = ? ORDER BY position", (rec.id,))
            rec.stages = [stage for s in rows if (stage := self._stage(s)) is not None]
        return self._settle([rec])[0]

    def _skipped(self, row: sqlite3.Row, table: str, exc: BadRow) -> None:
        self._warn(f"the run history {self.path}: {row_label(row, table)} does not parse ({exc}); skipped it "
                   "(the next 'pipe run' keeps a copy of the file and removes the row)")

    def _record(self, r: sqlite3.Row) -> RunRecord | None:
        """A ``runs`` row as a record, or None (with a warning) when it does not parse."""
        try:
            return RunRecord(**run_fields(r))
        except BadRow as exc:
            self._skipped(r, "runs", exc)
            return None

    def _stage(self, s: sqlite3.Row) -> dict[str, Any] | None:
        try:
            return stage_fields(s)
        except BadRow as exc:
            self._skipped(s, "stages", exc)
            return None

    def _settle(self, records: list[RunRecord]) -> list[RunRecord]:
        """Mark ``running`` records whose process is gone as ``interrupted`` (and store that if the file allows)."""
        dead = [r for r in records if r.status == "running" and not _alive(r.host, r.pid)]
        if dead:
            try:
                with self._connect() as con:
                    con.executemany("UPDATE runs SET status = 'interrupted' WHERE id = ? AND status = 'running'",
                                    [(r.id,) for r in dead])
            except (sqlite3.Error, OSError):
                pass  # a read-only or full history: the status is inferred again next time
            for r in dead:
                r.status = "interrupted"
        return records


def _read_only(path: Path) -> sqlite3.Connection:
    """A connection that cannot write: readers never change the file (a user's database named as a cache's
    history stays as it was), and a read-only cache folder or disk can still be read (issue 29, weak 3, 6).

    A WAL file needs its shared-memory file beside it, writable; where it cannot be (a read-only
    folder or file) the file is opened as immutable, which no writer can then be changing.
    """
    uri = path.resolve().as_uri()
    for mode in ("mode=ro", "immutable=1"):
        con = sqlite3.connect(f"{uri}?{mode}", uri=True, timeout=30.0, isolation_level=None)
        try:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.OperationalError as exc:
            con.close()
            if mode == "mode=ro" and ("unable to open" in str(exc) or "readonly" in str(exc)):
                continue
            raise
        except BaseException:
            con.close()
            raise
        if not tables:  # an empty file (a run stopped as it created it): no runs, read as such, unchanged
            con.executescript(";".join(stmt.replace("CREATE TABLE", "CREATE TEMP TABLE")
                                       for stmt in _SCHEMA.split(";") if "CREATE TABLE" in stmt))
            return con
        if "runs" not in tables or "stages" not in tables:
            con.close()
            raise sqlite3.DatabaseError("it is not a narmax-pipe run history (no runs and stages tables)")
        return con
    raise sqlite3.OperationalError("unable to open database file")  # not reached: immutable opens or raises


def _bad_rows(con: sqlite3.Connection) -> list[tuple[str, int, str, str | None]]:
    """(table, rowid, what is wrong, run id when readable) of every row that does not parse."""
    con.row_factory = sqlite3.Row
    con.text_factory = decode_text
    add_functions(con)
    bad = []
    for table, sql, parse in (("runs", SUSPECT_RUNS, run_fields), ("stages", SUSPECT_STAGES, stage_fields)):
        try:
            rows = con.execute(sql).fetchall()
        except sqlite3.OperationalError as exc:  # an SQLite without JSON functions: parse every row
            if "no such function" not in str(exc):
                raise
            rows = con.execute(f"SELECT rowid, * FROM {table}").fetchall()
        for row in rows:
            try:
                parse(row)
            except BadRow as exc:
                rid = row["id"] if table == "runs" else None
                readable = isinstance(rid, str) and rid == rid.encode("utf-8", "replace").decode()
                bad.append((table, row["rowid"], f"{row_label(row, table)}: {exc}", rid if readable else None))
    return bad


def _readable(con: sqlite3.Connection, table: str) -> list[sqlite3.Row]:
    """The rows of ``table`` a scan can reach in a damaged file: from the first rowid up, then from the last down."""
    rows: dict[int, sqlite3.Row] = {}
    for order in ("ASC", "DESC"):
        try:
            for row in con.execute(f"SELECT rowid, * FROM {table} ORDER BY rowid {order}"):
                if row["rowid"] in rows:
                    break
                rows[row["rowid"]] = row
        except sqlite3.DatabaseError:
            continue
    return list(rows.values())


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _prepare(con: sqlite3.Connection, wait: float = 30.0) -> None:
    """WAL mode and the schema, set up once per file and retried while another process does it.

    Switching the journal mode takes an exclusive lock that SQLite does not wait for (the busy
    timeout does not apply), so two processes creating the file at once can get "database is
    locked" straight away: retry for up to ``wait`` seconds, and skip the switch once it is done.
    """
    deadline = time.monotonic() + wait
    delay = 0.01
    while True:
        try:
            if con.execute("PRAGMA journal_mode").fetchone()[0].lower() != "wal":
                con.execute("PRAGMA journal_mode=WAL")
            if con.execute("SELECT count(*) FROM sqlite_master WHERE name = 'stages'").fetchone()[0] == 0:
                con.executescript(_SCHEMA)
            return
        except sqlite3.OperationalError as exc:
            if ("locked" not in str(exc) and "busy" not in str(exc)) or time.monotonic() > deadline:
                raise
            time.sleep(delay)
            delay = min(delay * 2, 0.5)


def _alive(host: str, pid: int) -> bool:
    # another machine's run: we cannot tell, so it stays "running"
    return host != socket.gethostname() or pid_alive(pid)


def diff_runs(a: RunRecord, b: RunRecord) -> dict[str, Any]:
    """What changed from run ``a`` to run ``b``: overrides, config, and per stage key, status, rows, metrics."""
    out: dict[str, Any] = {"a": a.id, "b": b.id, "config": {}, "overrides": {}, "stages": {}}
    for name in ("config", "config_hash", "git_rev", "status"):
        if getattr(a, name) != getattr(b, name):
            out["config"][name] = [getattr(a, name), getattr(b, name)]
    for k in sorted(set(a.overrides) | set(b.overrides)):
        if a.overrides.get(k) != b.overrides.get(k):
            out["overrides"][k] = [a.overrides.get(k), b.overrides.get(k)]
    sa, sb = {s["id"]: s for s in a.stages}, {s["id"]: s for s in b.stages}
    for sid in list(dict.fromkeys([*sa, *sb])):
        x, y = sa.get(sid, {}), sb.get(sid, {})
        change: dict[str, Any] = {}
        for name in ("key", "status", "rows"):
            if x.get(name) != y.get(name):
                change[name] = [x.get(name), y.get(name)]
        mx, my = x.get("metrics") or {}, y.get("metrics") or {}
        metrics = {m: [mx.get(m), my.get(m)] for m in sorted(set(mx) | set(my)) if mx.get(m) != my.get(m)}
        if metrics:
            change["metrics"] = metrics
        if change:
            out["stages"][sid] = change
    return out


__all__ = ["HISTORY_FILE", "History", "HistoryError", "RunRecord", "is_damage", "config_digest", "diff_runs", "git_revision", "new_run_id"]
