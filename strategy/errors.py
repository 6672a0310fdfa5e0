"""Typed errors of the grasp-strategy package.

``strategy`` must not import ``workcell``; the command module turns these into ``InputError``.
Each carries where the problem came from (a file path), the field and what is wrong.
"""

from __future__ import annotations


class StrategyError(Exception):
    """Base class of every error the strategy package raises on purpose."""

    def __init__(self, source: str, field: str | None, problem: str) -> None:
        self.source = str(source)
        self.field = field
        self.problem = problem
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(f"{where}: {problem}")


class TableError(StrategyError):
    """A decision table that cannot be used: missing column, value out of range, empty, inconsistent."""


class ModelError(StrategyError):
    """A model file of another format version, or a corrupt or incomplete one."""
