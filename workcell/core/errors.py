"""Typed errors of the workcell.

Library code raises these; only the CLI turns them into exit codes and one-line messages. ``strategy``
and ``perception`` may not import the workcell and have their own (``strategy.errors``, mapped to
:class:`InputError` by the strategy command; ``perception.errors.PerceptionInputError``, reported by the
CLI like an :class:`InputError`).
"""

from __future__ import annotations


class WorkcellError(Exception):
    """Base class of every error this project raises on purpose."""


class InputError(WorkcellError):
    """Bad input from a user: a file, a field and what is wrong with it (exit code 2).

    ``source`` names where the input came from (a file path, or ``--option`` for the command line),
    ``field`` the offending key (dotted for nested tables, e.g. ``species.apple.diameter_m``).
    """

    def __init__(self, source: str, field: str | None, problem: str) -> None:
        self.source = str(source)
        self.field = field
        self.problem = problem
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(" ".join(f"{where}: {problem}".splitlines()))  # one line, whatever the input held
