"""What the run history's self-check costs each run: finding rows that do not parse (``History.heal``).

Fills a history with ``--runs`` runs of ``--stages`` stages each, then times, in this run and on
this machine, the record of a run's start without the check (the baseline: one insert) and the
check alone (``PRAGMA quick_check``, then SQLite's scan of both tables through ``SUSPECT_RUNS``
and ``SUSPECT_STAGES`` plus Python's confirmation of the rows they select), as medians of
``--repeat``. The check runs in a thread while the run's stages compute.

    python bench/bench_history.py [--runs 1000] [--stages 10] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import statistics
import tempfile
import time
from pathlib import Path

from pipeline.history import History, _bad_rows, _prepare


def fill(path: Path, runs: int, stages: int) -> None:
    con = sqlite3.connect(path, isolation_level=None)
    _prepare(con)
    con.execute("BEGIN")
    for i in range(runs):
        rid = f"20261224-0000{i:06d}"
        con.execute("INSERT INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (rid, "door", "/home/u/configs/door.yaml", "0123456789abcdef", json.dumps({"terms.degree": i % 3}),
                     "0123456789ab", 1.7e9 + i, 1.7e9 + i + 5, "ok", "host", 4242, 5.0, None))
        con.executemany("INSERT INTO stages VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", [
            (rid, j, f"stage{j}", "narmax.ope", "hit", 0.25, "0123456789abcdef" * 2, json.dumps({"out": 1200}),
             json.dumps({"rmse": 0.0123, "terms": 7}), "[]", None) for j in range(stages)])
    con.execute("COMMIT")
    con.close()


def median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1000)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--stages", type=int, default=10)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="bench-history-"))
    history = History(folder)
    fill(history.path, args.runs, args.stages)
    con = sqlite3.connect(history.path, isolation_level=None)

    def insert_only() -> None:
        con.execute("INSERT INTO runs (id, pipeline, config, config_hash, overrides, started, status, host, pid) "
                    "VALUES (?, 'b', 'c', 'h', '{}', ?, 'running', 'x', 1)", (f"bench-{time.time_ns()}", time.time()))

    baseline = median_ms(insert_only, args.repeat)
    structure = median_ms(lambda: con.execute("PRAGMA quick_check(3)").fetchall(), args.repeat)
    rows = median_ms(lambda: _bad_rows(con), args.repeat)
    check = structure + rows
    print(f"{args.runs} runs x {args.stages} stages: recording a start {baseline:.2f} ms; the check "
          f"{check:.1f} ms = quick_check {structure:.1f} + rows {rows:.1f} ({check / baseline:.0f}x the record, "
          f"{check * 1000 / (args.runs * (args.stages + 1)):.2f} us a row), in a thread while the run computes")


if __name__ == "__main__":
    main()
