"""Every test starts from, and leaves, the same process-wide plugin manager.

pluggy's own tests build a fresh ``PluginManager`` per test and llm's undo their
registrations in ``try/finally``; here an autouse fixture does the undoing for the
manager that ``pipe`` and ``pipeline.run`` share (``pipeline.plugins.get_plugin_manager``):
whatever a test registers on it, or a manager it puts in its place, is gone after the test,
so no test validates a config against another test's plugins. Tests that want a manager of
their own take ``builtin_pm`` (built-ins only) or, under ``tests/pipeline``, ``pm`` (the toy
plugin only).
"""

from __future__ import annotations

import os

import pytest

from pipeline import plugins


@pytest.fixture(autouse=True)
def isolated_plugin_manager():
    """Undo, after each test, every change to the shared manager: registrations and replacement.

    The shared manager is built once, before the first test, so each test can be compared with it.
    """
    shared = plugins.get_plugin_manager()
    names = {name for name, _ in shared.pm.list_name_plugin()}
    yield
    plugins._default = shared
    added = [name for name, _ in shared.pm.list_name_plugin() if name not in names]
    for name in added:
        shared.unregister(name)
    if added:
        shared._executors = None


@pytest.fixture(autouse=True, scope="session")
def private_run_index(tmp_path_factory):
    """``pipe run`` records the caches it used per user (pipeline/run_index.py): in the tests', not in ~.

    Session-scoped, so the module- and session-scoped fixtures that run pipelines (and the
    subprocesses they start, which inherit the environment) write there too.
    """
    before = os.environ.get("PIPE_STATE_DIR")
    os.environ["PIPE_STATE_DIR"] = str(tmp_path_factory.mktemp("pipe-state"))
    yield
    if before is None:
        os.environ.pop("PIPE_STATE_DIR", None)
    else:
        os.environ["PIPE_STATE_DIR"] = before


@pytest.fixture
def builtin_pm() -> plugins.PluginManager:
    """A fresh manager with the built-in plugins and no entry points."""
    return plugins.PluginManager(load_entry_points=False)
