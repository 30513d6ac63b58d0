"""The errors every layer raises for bad input: ``UserError`` and ``ConfigError`` (one line for a CLI).

They sit below ``saccl.config`` and ``saccl.safeio``, which both raise them.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["ConfigError", "UserError", "join_path"]


def join_path(prefix: str, path: str) -> str:
    """``join_path("obstacles[1]", "size") == "obstacles[1].size"``; index parts attach without a dot."""
    if not prefix:
        return path
    if not path:
        return prefix
    return prefix + path if path.startswith("[") else f"{prefix}.{path}"


class UserError(Exception):
    """Bad input, not a bug: a CLI reports it as one ``error:`` line with exit status 2. The errors of
    the packages above the base (scenario sampling, replay, checkpoints) subclass it."""


class ConfigError(ValueError, UserError):
    """A config value is missing, unknown, of the wrong type or out of range.

    ``path`` names the field (``"obstacles[1].size"``, empty for the top level), ``source`` the file it
    came from (empty when not from a file), ``message`` the problem. ``str(err)`` joins all three.
    """

    def __init__(self, message: str, path: str = "", source: str = "") -> None:
        self.message = message
        self.path = path
        self.source = source
        super().__init__(self._text())

    def _text(self) -> str:
        path = self.path if len(self.path) <= 120 else self.path[:117] + "..."  # a 5,000-character --set key
        return ": ".join(p for p in (self.source, path, self.message) if p)

    def __str__(self) -> str:
        return self._text()

    def at(self, prefix: str) -> ConfigError:
        """The same error one level deeper: ``path`` becomes ``prefix.path``."""
        return ConfigError(self.message, join_path(prefix, self.path), self.source)

    def in_file(self, source: str | Path) -> ConfigError:
        """The same error, attributed to the file ``source``."""
        return ConfigError(self.message, self.path, str(source))
