from __future__ import annotations

import importlib
import sys

from pipeline import StageSpec, codehash


def make_package(root, lib_body: str) -> None:
    pkg = root / "hashpkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "lib.py").write_text(lib_body)
    (pkg / "data").mkdir(exist_ok=True)
    (pkg / "data" / "world.yaml").write_text("width: 1.0\n")
    (pkg / "unrelated.py").write_text("X = 1\n")
    (pkg / "plugin.py").write_text(
        "def run(inputs, params, ctx):\n"
        "    from hashpkg.lib import value  # imported lazily: still part of the closure\n"
        "    return value()\n"
    )


def spec_hash() -> str:
    codehash._origin.cache_clear()
    codehash._read.cache_clear()
    codehash._imports.cache_clear()
    codehash._package_data.cache_clear()
    codehash._package_roots.cache_clear()
    sys.modules.pop("hashpkg.plugin", None)
    module = importlib.import_module("hashpkg.plugin")
    return codehash.code_hash(StageSpec("h.run", module.run, doc="Hashed."))


def test_code_hash_follows_lazy_imports_and_package_data(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        make_package(tmp_path, "def value():\n    return 1\n")
        first = spec_hash()
        assert "hashpkg.lib" in codehash.module_closure("hashpkg.plugin")
        assert "hashpkg.unrelated" not in codehash.module_closure("hashpkg.plugin")
        (tmp_path / "hashpkg" / "unrelated.py").write_text("X = 2\n")
        assert spec_hash() == first  # a module the stage does not import
        (tmp_path / "hashpkg" / "lib.py").write_text("def value():\n    return 2\n")
        second = spec_hash()
        assert second != first
        (tmp_path / "hashpkg" / "data" / "world.yaml").write_text("width: 0.7\n")
        assert spec_hash() != second
    finally:
        for name in [m for m in sys.modules if m.startswith("hashpkg")]:
            del sys.modules[name]
