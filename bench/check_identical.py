"""Prove a refactor of narmax bit for bit: hashes of its results, recorded before and compared after.

Three families of results, each hashed to the byte:

* ``select_model``: 288 selections (6 problems x 24 rule sets, each from the data and from its
  R factor), every field of the ``Selection`` (terms, ERR, coefficients, standard errors, RSS,
  criterion values, path, aliases, warnings);
* ``narmax.ope`` / ``narmax.identify`` called as stages on small simulated data with every
  strategy and estimator (one-step, noise models, free-run search, held-out choice with every
  generator, IV, bootstrap, pruning, the direct pass): the output tables (IPC bytes), their
  metadata, the warnings and metrics;
* every output of every ``narmax.*`` stage of the committed configs, run into a fresh cache:
  the stored files' bytes (the manifest aside, which holds the cache key).

Usage::

    python bench/check_identical.py record BEFORE.json [--configs] [--cache DIR]
    python bench/check_identical.py compare BEFORE.json [--configs] [--cache DIR]

``compare`` prints each difference and exits 1 if there is one. ``bench/check_identical_before.json``
holds the hashes recorded on main at 8718ea2, before issue 30's move (the 288 selections, the
stage cases, and the narmax outputs of door_raw, door_simplified and the two examples;
door_perception's simulations did not finish on the loaded machine that session). The sub-package move of
December 2026 was checked this way (the 288 selections and the configs' narmax stages);
issue 30's identification layer reuses it.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import polars as pl

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CONFIGS = ("configs/door_raw.yaml", "configs/door_simplified.yaml", "configs/door_perception.yaml",
           "configs/examples/own_robot.yaml", "configs/examples/robot_response.yaml")


def _select_model():
    """``select_model`` called with the rules as keywords, whether it takes them so or as one ``Rules`` value."""
    try:
        from plugins.narmax.selection.select import select_model
    except ImportError:  # before issue 30
        from plugins.narmax.selection.ope import select_model
    import inspect

    if "rules" not in inspect.signature(select_model).parameters:
        return select_model
    from plugins.narmax.types import Rules

    def with_rules(A, b, names, n, *, output="y", **rules):
        return select_model(A, b, names, n, output=output, rules=Rules(**rules))

    return with_rules


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(str(p.dtype).encode() + str(p.shape).encode() + np.ascontiguousarray(p).tobytes())
        elif isinstance(p, bytes):
            h.update(p)
        else:
            h.update(json.dumps(p, sort_keys=True, default=repr).encode())
        h.update(b"\x00")
    return h.hexdigest()


def _selection_digest(s) -> str:
    return _digest(s.output, list(s.terms), np.asarray(s.err), np.asarray(s.coefficients), np.asarray(s.std_errors),
                   repr(s.rss), repr(s.sigma2), s.n_samples, repr(s.criterion_value), s.chosen_from, s.stop,
                   repr(s.yy), s.algorithm, s.path, s.aliases, list(s.warnings))


def problems() -> dict[str, tuple[np.ndarray, np.ndarray, list[str]]]:
    """Six candidate problems: plain, correlated, an exact alias, badly scaled, a zero output, few rows."""
    rng = np.random.default_rng(30)
    out = {}
    n, m = 400, 12
    X = rng.normal(size=(n, m))
    y = X[:, 0] - 0.5 * X[:, 3] + 0.2 * X[:, 7] ** 1 + rng.normal(0, 0.05, n)
    out["plain"] = (X, y)
    C = X @ np.triu(np.full((m, m), 0.3)) + X
    out["correlated"] = (C, C[:, 1] + 0.3 * C[:, 5] + rng.normal(0, 0.1, n))
    A = X.copy()
    A[:, 4] = 2 * A[:, 0] - A[:, 2]
    out["alias"] = (A, A[:, 4] + A[:, 6] + rng.normal(0, 0.01, n))
    S = X * np.logspace(-6, 6, m)
    out["scaled"] = (S, S[:, 2] * 1e-3 + S[:, 9] * 1e-9 + rng.normal(0, 0.01, n))
    out["zero"] = (X, np.zeros(n))
    F = rng.normal(size=(20, m))
    out["few_rows"] = (F, F[:, 1] - F[:, 2] + rng.normal(0, 0.1, 20))
    return {k: (a, b, [f"x{i}" for i in range(a.shape[1])]) for k, (a, b) in out.items()}


def rule_sets() -> list[dict]:
    """24 rule sets: six stopping rules x pruning none/backward x two depths."""
    rules = []
    for criterion in ("err_tol", "n_terms", "aic", "bic", "fpe", "lilc"):
        for prune in ("none", "backward"):
            for depth in (5, 30):
                r = {"criterion": criterion, "prune": prune, "max_terms": depth}
                if criterion == "n_terms":
                    r["n_terms"] = 3 if depth == 5 else 6
                if criterion == "err_tol":
                    r["err_tol"] = 1e-2 if depth == 5 else 1e-4
                rules.append(r)
    return rules


def select_model_hashes() -> dict[str, str]:
    select_model = _select_model()
    out = {}
    for name, (X, y, names) in problems().items():
        R = np.linalg.qr(np.column_stack([X, y]), mode="r")
        m = X.shape[1]
        for i, rules in enumerate(rule_sets()):
            s = select_model(X, y, names, X.shape[0], output="y", **rules)
            out[f"select_model/{name}/{i}/data"] = _selection_digest(s)
            s = select_model(R[:, :m], R[:, m], names, X.shape[0], output="y", **rules)
            out[f"select_model/{name}/{i}/r"] = _selection_digest(s)
    return out


def _table_digest(t) -> str:
    df = t.df.collect() if isinstance(t.df, pl.LazyFrame) else t.df
    buf = io.BytesIO()
    df.write_ipc(buf)
    return _digest(buf.getvalue(), dict(t.meta), list(t.files))


def _narx(n: int, seed: int, episodes: int = 1) -> pl.DataFrame:
    rng = np.random.default_rng(seed)
    u, r, w, y = rng.uniform(-1, 1, n), rng.normal(0, 0.3, n), rng.normal(0, 0.02, n), np.zeros(n)
    e = np.zeros(n)
    for k in range(2, n):
        e[k] = w[k] + 0.4 * w[k - 1]
        y[k] = 0.5 * y[k - 1] + u[k - 1] + 0.3 * u[k - 1] ** 2 - 0.2 * y[k - 2] + e[k]
    u2 = u + r
    return pl.DataFrame({"episode": np.repeat([f"e{i}" for i in range(episodes)], -(-n // episodes))[:n],
                         "u": u2, "r": r, "y": y, "z": 0.7 * y + 0.1 * u2})


#: The cases without a selection are one-step ones (stated in ``stage_hashes``: the default of the
#: recorded code, which issue 33 changed to held_out_paired).
STAGE_CASES: dict[str, dict] = {
    "default": {},
    "aic_backward": {"criterion": "aic", "prune": "backward"},
    "err_tol": {"criterion": "err_tol", "err_tol": 1e-3},
    "n_terms": {"criterion": "n_terms", "n_terms": 4},
    "direct": {"algorithm": "direct", "domain": False},
    "tsqr_chunks": {"algorithm": "tsqr", "chunk_rows": 97},
    "noise": {"noise_lags": 2},
    "noise2": {"noise_lags": 2, "noise_degree": 2, "noise_max_iter": 5},
    "free_run": {"selection": "free_run"},
    "free_run_folds_refine": {"selection": "free_run", "folds": 2, "refine": True, "search_start": "first_term",
                              "min_improvement": 0.02},
    "held_out": {"selection": "held_out"},
    "held_out_some": {"selection": "held_out", "generators": ["one_step", "pruned", "simulation"],
                      "holdout": "blocks", "holdout_folds": 4},
    "held_out_noise": {"selection": "held_out", "noise_lags": 2, "refine_structures": 2},
    "iv": {"estimator": "iv"},
    "bootstrap": {"bootstrap": 5},
    "outputs": {"outputs": ["z"], "closed_loop_threshold": 1.0},
}


DEPRECATION = "narmax.ope: flat parameter(s)"  # the note issue 30 added for the flat spelling


def _stage_case(narmax_ope, OpeParams, regs, params: dict) -> dict[str, str]:
    """Digests of one narmax.ope call's tables, warnings (deprecation notes aside) and metrics."""
    from pipeline import SimpleContext

    ctx = SimpleContext()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            tables = narmax_ope({"regressors": regs}, OpeParams(**params), ctx)
        except Exception as exc:  # noqa: BLE001 - an error is a result too
            return {"": _digest("error", type(exc).__name__, str(exc))}
    out = {f"/{name}": _table_digest(t) for name, t in tables.items()}
    out["/warnings"] = _digest([str(w) for w in ctx.warnings if not str(w).startswith(DEPRECATION)])
    out["/metrics"] = _digest({k: repr(v) for k, v in ctx.metrics.items()})
    return out


def stage_hashes() -> dict[str, str]:
    from pipeline import SimpleContext, Table
    from plugins.narmax.stages import (
        IdentifyParams,
        OpeParams,
        RegressorsParams,
        narmax_identify,
        narmax_ope,
        narmax_regressors,
    )

    try:
        from plugins.narmax.stages import nest_flat_ope_keys as nest
    except ImportError:  # before issue 30
        nest = None
    reg_params = {"inputs": ["u"], "output": ["y", "z"], "degree": 2, "input_lags": [1, 2], "output_lags": 2,
                  "instruments": ["r"], "instrument_lags": [1, 2, 3]}
    out = {}
    for data_name, df in {"one": _narx(600, 0), "episodes": _narx(900, 1, episodes=3)}.items():
        regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg_params), SimpleContext())
        for case, params in STAGE_CASES.items():
            params = {"selection": "one_step", **params}  # the default before issue 33 made it held_out_paired
            flat = _stage_case(narmax_ope, OpeParams, regs, params)
            out.update({f"stage/{data_name}/{case}{k}": v for k, v in flat.items()})
            if nest is not None:  # the nested spelling gives the same bytes as the flat one
                nested = _stage_case(narmax_ope, OpeParams, regs, nest(params)[0])
                out.update({f"stage/{data_name}/{case}{k}/nested": v for k, v in nested.items() if flat[k] != v})
        ident = {"regressors": {k: v for k, v in reg_params.items() if not k.startswith("instrument")},
                 "ope": {"criterion": "aic", "prune": "backward"}, "slice_rows": 150}
        ctx = SimpleContext()
        tables = narmax_identify({"data": Table(df)}, IdentifyParams(**ident), ctx)
        for name, t in tables.items():
            out[f"identify/{data_name}/{name}"] = _table_digest(t)
    return out


def config_hashes(cache: Path, configs: tuple[str, ...] = CONFIGS) -> dict[str, str]:
    import pipeline

    out = {}
    for config in configs:
        run = pipeline.run(ROOT / config, cache=cache)
        assert run.ok, config
        for node in run.pipeline.stages.values():
            if not node.type.startswith("narmax.") or node.id not in run.stages:
                continue
            d = run.cache.entry_dir(run.key(node.id))
            for f in sorted(p for p in d.rglob("*") if p.is_file()):
                if f.name == "manifest.json":
                    continue
                out[f"config/{config}/{node.id}/{f.relative_to(d)}"] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def _variant_free(key: str) -> str:
    """A config key without the value hashes that sweep variant ids carry since issue 29 (``_0.45_-24ba7e44``)."""
    return re.sub(r"(_)-[0-9a-f]{8}(?=[,\]])", r"\1", key) if key.startswith("config/") else key


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("record", "compare"))
    ap.add_argument("file", type=Path)
    ap.add_argument("--configs", action="store_true", help="also run the committed configs (minutes)")
    ap.add_argument("--cache", type=Path, default=ROOT / "datasets" / "check-identical")
    ap.add_argument("--only", nargs="+", metavar="CONFIG", help="with --configs: these configs only (and only "
                    "their hashes are compared)")
    args = ap.parse_args()
    hashes = {**select_model_hashes(), **stage_hashes()}
    configs = tuple(args.only) if args.only else CONFIGS
    if args.configs:
        hashes.update(config_hashes(args.cache, configs))
    n_sel = sum(k.startswith("select_model/") for k in hashes)
    if args.mode == "record":
        args.file.write_text(json.dumps(hashes, indent=1, sort_keys=True))
        print(f"recorded {len(hashes)} hashes ({n_sel} select_model results) in {args.file}")
        return 0
    before = {_variant_free(k): v for k, v in json.loads(args.file.read_text()).items()}
    hashes = {_variant_free(k): v for k, v in hashes.items()}
    before = {k: v for k, v in before.items()
              if not k.startswith("config/") or (args.configs and any(k.startswith(f"config/{c}/") for c in configs))}
    diffs = sorted(k for k in before.keys() | hashes.keys() if before.get(k) != hashes.get(k))
    for k in diffs:
        print(f"DIFFERS {k}: before {before.get(k, 'absent')[:12]}, after {hashes.get(k, 'absent')[:12]}")
    print(f"{len(hashes) - len(diffs)} of {len(before.keys() | hashes.keys())} identical "
          f"({n_sel} select_model results); {len(diffs)} differ")
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
