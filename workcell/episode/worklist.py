"""The work list: the fruit the robot has seen and not handled yet, all from its cameras.

The platform survey fills it once and it is worked through nearest first; fruit the wrist camera sees
well that nobody handled join it (:meth:`WorkList.note_discoveries`); when it runs out, a fresh survey
catches fruit that were hidden or have moved, then once an episode the wrist camera's sweep, and the
episode ends when those find nothing new.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from perception.pipeline import Percept
from workcell.core.records import MATCH_RADIUS_M

log = logging.getLogger(__name__)


def _centre(percept: Percept) -> np.ndarray:
    return np.asarray(percept.measurement.centre_world_m)


class WorkList:
    """Percepts to pick and the centres already handled (a percept within ``MATCH_RADIUS_M`` of one is done)."""

    def __init__(self, working_section, swept: bool = False) -> None:
        """``swept``: True when the episode has no wrist sweep to make."""
        self.section = working_section
        self.percepts: list[Percept] | None = None
        """Every fruit seen so far: the last survey's, then those the wrist camera found (None before a survey)."""
        self.handled_centres: list[np.ndarray] = []
        self.swept = swept

    def __len__(self) -> int:
        return len(self.percepts or [])

    def handle(self, percept: Percept) -> int:
        """Mark ``percept``'s fruit handled; its number among those handled."""
        self.handled_centres.append(np.asarray(percept.measurement.centre_world_m, dtype=float))
        return len(self.handled_centres) - 1

    def unhandled(self, percepts: list[Percept]) -> list[Percept]:
        done = self.handled_centres
        return [q for q in percepts if all(np.linalg.norm(_centre(q) - c) > MATCH_RADIUS_M for c in done)]

    def nearest(self, survey: Callable[[], list[Percept]], sweep: Callable[[], int],
                here_m: Callable[[], np.ndarray]) -> Percept | None:
        """The nearest fruit seen and not handled yet (the lift axis counts double), from the last fruit
        handled (the arm comes back from the bins to the canopy: a short tour along the wall), or from
        ``here_m()`` before the first. When none is left: ``survey()`` replaces the list; then, once,
        ``sweep()`` adds to it. None when nothing is left after those."""
        candidates = self.unhandled(self.percepts or [])
        if not candidates:
            self.percepts = survey()
            candidates = self.unhandled(self.percepts)
        if not candidates and not self.swept:
            self.swept = True
            sweep()
            candidates = self.unhandled(self.percepts)
        if not candidates:
            return None
        here = self.handled_centres[-1] if self.handled_centres else here_m()
        weights = np.array([1.0, 1.0, 2.0])
        return min(candidates, key=lambda q: float(np.linalg.norm((_centre(q) - here) * weights)))

    def note_discoveries(self, percepts: list[Percept], visible_min: float) -> None:
        """Fruit the wrist camera sees that the platform cameras missed (behind leaves or other fruit from
        the platform) join the list. Only views not cut by the border, at least ``visible_min`` seen (up
        close the fingers or a leaf edge must not send the arm after a fragment), in the working section."""
        known = [_centre(q) for q in self.percepts or []] + list(self.handled_centres)
        for q in percepts:
            m = q.measurement
            centre = np.asarray(m.centre_world_m)
            if ("cut_by_border" in m.flags or m.visible_fraction < visible_min
                    or not self.section.contains(centre, -0.05)):
                continue
            if all(np.linalg.norm(centre - c) > MATCH_RADIUS_M for c in known):
                log.debug("wrist camera: a fruit the survey missed at %s", np.round(centre, 3))
                self.percepts = [*(self.percepts or []), q]
                known.append(centre)
