"""Exceptions raised by gaitopt.

Every error that a user can cause with an input file is a :class:`ConfigError`: it names the file,
the key (a dotted path such as ``links.torso.mass.value``), the bad value and what is allowed, so the
CLI can print it as one readable message and exit with code 2 instead of a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

_MISSING = object()


class GaitoptError(Exception):
    """Base class of every error gaitopt raises on purpose."""


@dataclass
class ConfigProblem:
    """One problem found in one input file."""

    key: str
    message: str
    value: object = _MISSING
    allowed: str | None = None

    def render(self) -> str:
        text = f"{self.key or '<top level>'}: {self.message}"
        if self.value is not _MISSING:
            shown = repr(self.value)
            if len(shown) > 80:
                shown = shown[:77] + "..."
            text += f" (got {shown})"
        if self.allowed:
            text += f"; allowed: {self.allowed}"
        return text


@dataclass
class ConfigError(GaitoptError):
    """A configuration file (model or run) that cannot be used, with every problem found in it."""

    file: Path | str | None
    problems: list[ConfigProblem] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__init__(str(self))

    @classmethod
    def single(cls, file, key: str, message: str, value: object = _MISSING,
               allowed: str | None = None) -> "ConfigError":
        return cls(file, [ConfigProblem(key, message, value, allowed)])

    def __str__(self) -> str:
        where = str(self.file) if self.file is not None else "<config>"
        if len(self.problems) == 1:
            return f"{where}: {self.problems[0].render()}"
        lines = [f"{where}: {len(self.problems)} problems"]
        lines += [f"  - {p.render()}" for p in self.problems]
        return "\n".join(lines)

    @property
    def keys(self) -> list[str]:
        return [p.key for p in self.problems]
