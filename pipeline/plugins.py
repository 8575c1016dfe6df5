"""The plugin manager: built-ins, entry-point plugins and plugins named in a config.

Built-in plugins are listed in ``DEFAULT_PLUGINS`` and registered exactly as
third-party ones are: by importing a module and handing it to pluggy.
Third-party plugins are found through the ``narmax_pipe`` entry-point group
and through a pipeline's ``plugins:`` list (a dotted module name or a path to
a ``.py`` file, so a custom plugin works without packaging).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any

import pluggy

from pipeline import hookspecs
from pipeline.errors import PipeError
from pipeline.stage import StageSpec

ENTRY_POINT_GROUP = "narmax_pipe"

DEFAULT_PLUGINS: tuple[str, ...] = (
    "plugins.scitos.plugin",
    "plugins.ingest.plugin",
    "plugins.laser.plugin",
    "plugins.narmax.plugin",
    "plugins.stability.plugin",
    "plugins.report.plugin",
    "plugins.table.plugin",
    "plugins.excite.plugin",
)


class PluginLoadError(PipeError):
    """A plugin module could not be imported or registered."""

    exit_code = 2


class DuplicateStageError(PipeError):
    exit_code = 2


#: Plugins imported from a file path, by module name: worker processes load them again.
PATH_PLUGINS: dict[str, str] = {}


def _module_from_path(path: Path) -> ModuleType:
    """Import a plugin from a file path under a stable, path-derived module name.

    The name is stable so that worker processes (forked) and the code hash
    agree on it; registering it in ``sys.modules`` lets pickled references to
    its functions resolve.
    """
    path = path.resolve()
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:10]
    name = f"pipe_plugin_{path.stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PluginLoadError(f"cannot load plugin file {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    PATH_PLUGINS[name] = str(path)
    return module


def load_path_plugins(paths: dict[str, str]) -> None:
    """Import plugins by path in a fresh worker process, under the names the parent gave them."""
    for path in paths.values():
        _module_from_path(Path(path))


def import_plugin(ref: str, base_dir: Path | None = None) -> ModuleType:
    """Import a plugin by dotted module name or by ``.py`` file path.

    Relative paths are resolved against ``base_dir`` (the config's folder).
    """
    try:
        if ref.endswith(".py") or os.sep in ref or "/" in ref:
            path = Path(ref).expanduser()
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            if not path.exists():
                raise PluginLoadError(f"plugin file {str(path)!r} does not exist")
            return _module_from_path(path)
        return importlib.import_module(ref)
    except PluginLoadError:
        raise
    except Exception as exc:  # an import error of any kind: report it, do not crash
        raise PluginLoadError(f"plugin {ref!r} failed to import: {type(exc).__name__}: {exc}") from exc


class _TraceWriter:
    def __call__(self, *args: Any) -> None:
        print("[pipe trace]", *args, file=sys.stderr)


class PluginManager:
    """A pluggy manager plus the stage registry built from ``pipe_register_stages``."""

    def __init__(self, *, load_defaults: bool = True, load_entry_points: bool = True):
        self.pm = pluggy.PluginManager("narmax_pipe")
        self.pm.add_hookspecs(hookspecs)
        self._stages: dict[str, StageSpec] | None = None
        self._executors: dict[str, Callable[[int], Any]] | None = None
        self._tracing = bool(os.environ.get("PIPE_TRACE_HOOKS"))
        if self._tracing:
            self.pm.trace.root.setwriter(_TraceWriter())
            self.pm.enable_tracing()
        self.register_module("pipeline.executors")
        if load_defaults and not os.environ.get("PIPE_NO_BUILTINS"):
            for name in DEFAULT_PLUGINS:
                self.register_module(name)
        if load_entry_points:
            try:
                self.pm.load_setuptools_entrypoints(ENTRY_POINT_GROUP)
            except Exception as exc:
                raise PluginLoadError(f"an entry-point plugin failed to load: {exc}") from exc

    # -- registration -----------------------------------------------------
    def register_module(self, ref: str, base_dir: Path | None = None) -> str:
        """Import and register a plugin; returns the name it is registered under."""
        module = import_plugin(ref, base_dir)
        name = module.__name__
        if self.pm.get_plugin(name) is None and not self.pm.is_registered(module):
            self.pm.register(module, name=name)
            self._stages = None
        return name

    def derive(self) -> PluginManager:
        """A new manager holding this one's plugins, for a pipeline to add its config's plugins to.

        Loading a config must not change how another one validates (pytest
        builds a fresh ``PluginManager`` per test for the same reason), so a
        config's ``plugins:`` are registered on a derived manager that the
        loaded pipeline carries, never on the manager it was loaded with.
        Copying registrations costs no import and no entry-point scan.
        """
        child = PluginManager(load_defaults=False, load_entry_points=False)
        for name, plugin in self.pm.list_name_plugin():
            if child.pm.get_plugin(name) is None and not child.pm.is_registered(plugin):
                child.pm.register(plugin, name=name)
        return child

    def register(self, plugin: object, name: str | None = None) -> str:
        registered = self.pm.register(plugin, name=name)
        self._stages = None
        return registered or ""

    def unregister(self, name: str) -> None:
        self.pm.unregister(name=name)
        self._stages = None

    @property
    def hook(self):
        return self.pm.hook

    # -- stages -----------------------------------------------------------
    @property
    def stages(self) -> dict[str, StageSpec]:
        if self._stages is None:
            self._stages = self._collect_stages()
        return self._stages

    def _collect_stages(self) -> dict[str, StageSpec]:
        stages: dict[str, StageSpec] = {}
        for impl in self.pm.hook.pipe_register_stages.get_hookimpls():
            plugin_name = self.pm.get_name(impl.plugin) or repr(impl.plugin)

            def register(spec: StageSpec, _plugin: str = plugin_name) -> None:
                if not isinstance(spec, StageSpec):
                    raise PluginLoadError(f"plugin {_plugin} registered {spec!r}, not a StageSpec")
                if spec.name in stages:
                    other = stages[spec.name].plugin
                    raise DuplicateStageError(
                        f"stage type {spec.name!r} is registered by both {other} and {_plugin}"
                    )
                stages[spec.name] = replace(spec, plugin=_plugin)

            try:
                self._register_stages_of(impl, plugin_name, register, stages)
            except PipeError:
                raise
            except Exception as exc:
                raise PluginLoadError(f"plugin {plugin_name} failed to register its stages: "
                                      f"{type(exc).__name__}: {exc}") from exc
        _check_requirements(stages)
        return stages

    def _register_stages_of(self, impl: Any, plugin_name: str, register: Callable[[StageSpec], None],
                            stages: dict[str, StageSpec]) -> None:
        """Call one plugin's ``pipe_register_stages``, traced like every other hook call.

        The implementations are called one by one (to know which plugin registers
        which stage), which bypasses pluggy's hook-call monitoring, so the trace
        lines ``PIPE_TRACE_HOOKS`` prints for other hooks are written here.
        """
        if not self._tracing:
            impl.function(register=register)
            return
        hooktrace = self.pm.trace.root.get("hook")
        before = set(stages)
        hooktrace.root.indent += 1
        hooktrace("pipe_register_stages", {"plugin": plugin_name, "register": register})
        try:
            impl.function(register=register)
            hooktrace("finish", "pipe_register_stages", "-->", sorted(set(stages) - before))
        finally:
            hooktrace.root.indent -= 1

    def executors(self) -> dict[str, Callable[[int], Any]]:
        if self._executors is None:
            found: dict[str, Callable[[int], Any]] = {}

            def register(name: str, factory: Callable[[int], Any]) -> None:
                found[name] = factory

            self.pm.hook.pipe_register_executors(register=register)
            self._executors = found
        return self._executors

    def plugin_hooks(self) -> dict[str, list[str]]:
        """Plugin name -> the hooks it implements (for ``pipe plugins``)."""
        out: dict[str, list[str]] = {}
        for name, plugin in self.pm.list_name_plugin():
            hooks = sorted(h.name for h in self.pm.get_hookcallers(plugin) or [])
            out[name] = hooks
        return out


def _check_requirements(stages: dict[str, StageSpec]) -> None:
    """Every ``requires`` of a spec names a plugin whose stage types (``narmax.*``) are registered."""
    namespaces = {name.split(".", 1)[0] for name in stages}
    problems = []
    for spec in stages.values():
        missing = [r for r in spec.requires if r not in namespaces]
        if missing:
            problems.append(f"stage type {spec.name!r} (plugin {spec.plugin}) requires the plugin(s) "
                            f"{', '.join(missing)} (stage types {', '.join(m + '.*' for m in missing)}), "
                            "which are not registered")
    if problems:
        raise PluginLoadError("; ".join(problems))


_default: PluginManager | None = None


def get_plugin_manager() -> PluginManager:
    """The process-wide manager with built-ins and entry-point plugins loaded.

    Nothing registers into it after it is built: a pipeline's own plugins go
    on a manager derived from it (``PluginManager.derive``).
    """
    global _default
    if _default is None:
        _default = PluginManager()
    return _default
