"""The cue registry: built-in cues plus plugins from the ``monohazard.cues`` entry points.

Loading is lazy and by name, as Nav2 loads only the plugins a costmap lists: asking for a cue
imports that cue's module (built-in) or loads that one entry point, nothing else. A broken
installed plugin therefore only fails the configurations that name it.

A plugin is validated when it is registered (wrong base class, missing or invalid
``Config``, bad name, duplicate name) and the error carries the plugin, so a broken
plugin fails at start-up, not on the first frame.
"""

from __future__ import annotations

import importlib
import inspect
import re
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from pydantic import ValidationError

from monohazard.cues.base import Cue, CueConfig
from monohazard.cues.errors import PluginError, UnknownCueError

ENTRY_POINT_GROUP = "monohazard.cues"
NAME_RE = re.compile(r"^[a-z][a-z0-9_]{0,63}$")

# name -> "module:Class" of the cues that ship with monohazard (imported when first needed).
BUILTIN_CUES: dict[str, str] = {
    "depth_oracle": "monohazard.cues.depth_oracle:DepthOracleCue",
    "expected_flow": "monohazard.cues.expected_flow:ExpectedFlowCue",
    "epipolar_depth": "monohazard.cues.epipolar_depth:EpipolarDepthCue",
    "cnn_depth": "monohazard.cues.cnn_depth:CnnDepthCue",
    "flow_discontinuity": "monohazard.cues.flow_discontinuity:FlowDiscontinuityCue",
    "box_model": "monohazard.cues.box_model:BoxModelCue",
    "plane_sweep": "monohazard.cues.plane_sweep:PlaneSweepCue",
}


class CueRegistry:
    """Maps cue names to validated :class:`~monohazard.cues.base.Cue` subclasses."""

    def __init__(self) -> None:
        self._cues: dict[str, type[Cue[Any]]] = {}

    def register(self, cls: type[Cue[Any]]) -> type[Cue[Any]]:
        """Validate and add a cue class; usable as a decorator. Returns ``cls``.

        Raises
        ------
        PluginError
            If the class breaks the contract; the message says which rule and carries the class.
        """
        if not inspect.isclass(cls) or not issubclass(cls, Cue):
            raise PluginError(cls, f"expected a subclass of monohazard.cues.base.Cue, got {cls!r}")
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not NAME_RE.match(name):
            raise PluginError(cls, f"expected class attribute name matching {NAME_RE.pattern}, got {name!r}")
        cfg = getattr(cls, "Config", None)
        if not (inspect.isclass(cfg) and issubclass(cfg, CueConfig)):
            raise PluginError(
                cls, f"expected class attribute Config, a subclass of monohazard.cues.base.CueConfig, got {cfg!r}"
            )
        if cfg.model_config.get("extra") != "forbid":
            raise PluginError(cls, "Config must forbid unknown fields (model_config extra='forbid')")
        try:
            cfg()
        except ValidationError as exc:
            raise PluginError(cls, f"Config() with its defaults is invalid: {exc.errors()[0]['msg']}") from exc
        if inspect.isabstract(cls):
            missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
            raise PluginError(cls, f"abstract methods not implemented: {missing}")
        for attr in ("produces", "consumes"):
            kinds = getattr(cls, attr, ())
            if not isinstance(kinds, tuple) or not all(inspect.isclass(k) for k in kinds):
                raise PluginError(cls, f"{attr} must be a tuple of product types (classes), got {kinds!r}")
        existing = self._cues.get(name)
        if existing is not None and existing is not cls:
            raise PluginError(
                cls, f"name {name!r} is already registered by {existing.__module__}.{existing.__qualname__}"
            )
        self._cues[name] = cls
        return cls

    def get(self, name: str) -> type[Cue[Any]]:
        """The cue class registered as ``name``, loading it on first use.

        Built-in names import their module; other names load the one entry point of that name in
        :data:`ENTRY_POINT_GROUP`.

        Raises
        ------
        UnknownCueError
            Listing the known names.
        PluginError
            When the plugin fails to import or breaks the contract (names the plugin).
        """
        cls = self._cues.get(name)
        if cls is not None:
            return cls
        if name in BUILTIN_CUES:
            return self.register(_import_object(BUILTIN_CUES[name]))
        eps = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
        if not eps:
            raise UnknownCueError(name, self.names())
        if len({ep.value for ep in eps}) > 1:
            raise PluginError(
                eps[0], f"cue {name!r} is advertised by several entry points: {', '.join(ep.value for ep in eps)}"
            )
        return self._load_entry_point(eps[0])

    def names(self) -> list[str]:
        """Registered, built-in and advertised (entry point) names; nothing is imported."""
        advertised = {ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)}
        return sorted(set(self._cues) | set(BUILTIN_CUES) | advertised)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self.names()

    def load_builtins(self) -> None:
        """Import and register every built-in cue."""
        for spec in BUILTIN_CUES.values():
            self.register(_import_object(spec))

    def load_entry_points(self, group: str = ENTRY_POINT_GROUP) -> list[PluginError]:
        """Register every cue advertised under ``group``; returns the plugins that failed (not raised)."""
        failed: list[PluginError] = []
        for ep in entry_points(group=group):
            try:
                self._load_entry_point(ep)
            except PluginError as exc:
                failed.append(exc)
        return failed

    def _load_entry_point(self, ep: EntryPoint) -> type[Cue[Any]]:
        try:
            obj = ep.load()
        except Exception as exc:
            raise PluginError(ep, f"entry point {ep.name!r} = {ep.value!r} failed to import: {exc}") from exc
        if getattr(obj, "name", None) != ep.name:
            raise PluginError(
                obj, f"entry point name {ep.name!r} differs from the class's name {getattr(obj, 'name', None)!r}"
            )
        return self.register(obj)


def _import_object(spec: str) -> type[Cue[Any]]:
    module, _, attr = spec.partition(":")
    obj = getattr(importlib.import_module(module), attr)
    if not (inspect.isclass(obj) and issubclass(obj, Cue)):
        raise PluginError(obj, f"{spec} is not a Cue subclass")
    return obj


_default: CueRegistry | None = None


def default_registry() -> CueRegistry:
    """The process-wide registry (cues are loaded by name when first asked for)."""
    global _default
    if _default is None:
        _default = CueRegistry()
    return _default
