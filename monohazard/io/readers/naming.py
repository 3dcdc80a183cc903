"""Natural order of file names: digits compare as numbers (frame_2 < frame_10)."""

from __future__ import annotations

import re
from pathlib import Path

_DIGITS = re.compile(r"(\d+)")


def natural_key(path: str | Path) -> tuple[tuple[int, int | str], ...]:
    """Sort key of a file name: text runs compare case-insensitively, digit runs as integers."""
    name = Path(path).name
    parts: list[tuple[int, int | str]] = []
    for i, part in enumerate(_DIGITS.split(name)):
        if i % 2:
            parts.append((0, int(part)))
        elif part:
            parts.append((1, part.lower()))
    return tuple(parts)


def natural_sorted(paths: list[Path]) -> list[Path]:
    """Paths in natural order of their names (ties broken by the full name)."""
    return sorted(paths, key=lambda p: (natural_key(p), p.name))
