"""The episode: the lifecycle and the paper's retry loop (:mod:`~workcell.episode.lifecycle`), the work
list (:mod:`~workcell.episode.worklist`), with the robot's skills and the referee wired beside each other.

``Episode`` (``reset``, ``next_target``, ``attempt``, ``pick``, ``run``, ``result``) is the public
lifecycle; :func:`run_episode` builds, runs and closes one.
"""

from workcell.core.records import AttemptResult, Target
from workcell.episode.lifecycle import Episode, EpisodeResult, run_episode

__all__ = ["AttemptResult", "Episode", "EpisodeResult", "Target", "run_episode"]
