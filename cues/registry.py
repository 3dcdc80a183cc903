"""The cue registry: built-in cues plus plugins from the ``monohazard.cues`` entry points.

A plugin is validated when it is registered (wrong base class, missing or invalid
``Config``, bad name, duplicate name) and the error carries the plugin, so a broken
plugin fails at start-up, not on the first frame.
"""

from __future__ import annotations

import importlib
import inspect
import re
from importlib.metadata import entry_points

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
    "multibaseline_sweep": "monohazard.cues.multibaseline_sweep:MultiBaselineSweepCue",
}


class CueRegistry:
    """Maps cue names to validated :class:`~monohazard.cues.base.Cue` subclasses."""

    def __init__(self) -> None:
        self._cues: dict[str, type[Cue]] = {}

    def register(self, cls: type[Cue]) -> type[Cue]:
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
        existing = self._cues.get(name)
        if existing is not None and existing is not cls:
            raise PluginError(
                cls, f"name {name!r} is already registered by {existing.__module__}.{existing.__qualname__}"
            )
        self._cues[name] = cls
        return cls

    def get(self, name: str) -> type[Cue]:
        """The cue class registered as ``name``.

        Raises
        ------
        UnknownCueError
            Listing the known names.
        """
        try:
            return self._cues[name]
        except KeyError:
            raise UnknownCueError(name, self.names()) from None

    def names(self) -> list[str]:
        return sorted(self._cues)

    def __contains__(self, name: object) -> bool:
        return name in self._cues

    def load_builtins(self) -> None:
        """Import and register the built-in cues."""
        for spec in BUILTIN_CUES.values():
            self.register(_import_object(spec))

    def load_entry_points(self, group: str = ENTRY_POINT_GROUP) -> None:
        """Register every cue advertised by installed distributions under ``group``."""
        for ep in entry_points(group=group):
            try:
                obj = ep.load()
            except Exception as exc:
                raise PluginError(ep, f"entry point {ep.name!r} = {ep.value!r} failed to import: {exc}") from exc
            if getattr(obj, "name", None) != ep.name:
                raise PluginError(
                    obj, f"entry point name {ep.name!r} differs from the class's name {getattr(obj, 'name', None)!r}"
                )
            self.register(obj)


def _import_object(spec: str) -> type[Cue]:
    module, _, attr = spec.partition(":")
    obj = getattr(importlib.import_module(module), attr)
    if not (inspect.isclass(obj) and issubclass(obj, Cue)):
        raise PluginError(obj, f"{spec} is not a Cue subclass")
    return obj


_default: CueRegistry | None = None


def default_registry() -> CueRegistry:
    """The process-wide registry: built-ins and entry-point plugins, loaded on first use."""
    global _default
    if _default is None:
        reg = CueRegistry()
        reg.load_builtins()
        reg.load_entry_points()
        _default = reg
    return _default
