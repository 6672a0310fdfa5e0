"""The named results of a pick: a fruit's outcome and the stage an attempt ended in.

Both are ``StrEnum``: each member *is* its string (``Outcome.PICKED == "picked"``, ``json.dumps`` writes
``"picked"``), so the JSON documents read as before while the code tests named members, not literals.
"""

from __future__ import annotations

from enum import StrEnum


class Outcome(StrEnum):
    """What became of a fruit, as the referee scores it (the JSON's ``outcome`` field, docs/architecture.md)."""

    PICKED = "picked"
    """Detached and landed in a bin, not bruised."""
    DROPPED = "dropped"
    """Off its stem, not in a bin (on the ground, on a branch, knocked off by another fruit's pick)."""
    DAMAGED = "damaged"
    """Bruised: a contact pressure over the scenario's limit, wherever it ended."""
    MISSED = "missed"
    """Still on its stem after the attempts (or a percept with no fruit behind it)."""
    UNREACHABLE = "unreachable"
    """No approach the arm could reach or plan to."""
    NOT_DETECTED = "not_detected"
    """The cameras never saw it."""
    RELEASED = "released"
    """Transient, never a final verdict: let go over its bin and still falling; scored once landed."""

    @classmethod
    def final(cls) -> tuple[Outcome, ...]:
        """The outcomes a fruit can end an episode with (every member but :attr:`RELEASED`), in order."""
        return tuple(o for o in cls if o is not cls.RELEASED)


class Stage(StrEnum):
    """The steps of a pick: where an attempt ended, and the pick stages timed in simulated time."""

    REACH = "reach"
    """To the pre-grasp pose, with the wrist camera's close look (also the way back to it after a failure)."""
    APPROACH = "approach"
    """The straight line from the pre-grasp pose to the grasp."""
    GRASP = "grasp"
    """Preshape, approach and close: the fingers on the fruit."""
    DETACH = "detach"
    """Pull (twisting or clipped), then weigh."""
    PLACE = "place"
    """Transport to the bin and let go."""
    DONE = "done"
    """Released over its bin."""
