"""Errors of the cue plugin system."""

from __future__ import annotations

from monohazard.errors import MonohazardError


class PluginError(MonohazardError):
    """A cue plugin is malformed. Carries the plugin (class or entry point) it is about."""

    def __init__(self, plugin: object, message: str) -> None:
        self.plugin = plugin
        label = getattr(plugin, "__qualname__", None) or repr(plugin)
        module = getattr(plugin, "__module__", None)
        where = f"{module}.{label}" if module and label else str(label)
        super().__init__(f"cue plugin {where}: {message}")


class UnknownCueError(MonohazardError, KeyError):
    """A configuration names a cue that is not registered."""

    def __init__(self, name: str, known: list[str]) -> None:
        self.name = name
        self.known = known
        super().__init__(f"unknown cue {name!r}; known cues: {', '.join(known) or '(none)'}")

    def __str__(self) -> str:
        return str(self.args[0])


class ProductError(MonohazardError):
    """A shared per-frame product was asked for but not built, or declared inconsistently."""

    def __init__(self, product: str, message: str) -> None:
        self.product = product
        super().__init__(f"product {product}: {message}")
