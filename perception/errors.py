"""Typed errors of the perception package.

``perception`` must not import ``workcell``, so it has errors of its own; the CLI reports a
:class:`PerceptionInputError` like the workcell's ``InputError`` (exit code 2, one line naming where the
input came from, the field and what is wrong), as ``strategy.errors`` is reported by its command.
"""

from __future__ import annotations


class PerceptionError(Exception):
    """Base class of every error the perception package raises on purpose."""


class PerceptionInputError(PerceptionError):
    """Bad input from a user (camera parameters): ``source`` names where it came from, ``field`` the key."""

    def __init__(self, source: str, field: str | None, problem: str) -> None:
        self.source = str(source)
        self.field = field
        self.problem = problem
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(f"{where}: {problem}")
