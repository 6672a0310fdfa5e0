"""Joint-space motion planning with OMPL around an injected validity function.

Simulator-free core: :func:`plan`, :func:`time_parameterize`, :func:`solve_ik` (on any kinematics
provider), :func:`cartesian_path`, path re-checking and OMPL benchmark logs. The one module that
imports pybullet, :mod:`planning.pybullet_checker`, is loaded only when its names are used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from planning.ompl_planner import plan
from planning.planners import PLANNERS, canonical_planner_name, planner_names
from planning.results import IKResult, PlanFailure, PlanResult, Trajectory
from planning.timing import time_parameterize
from planning.verify import PathCheck, joint_step_for_tcp, recheck_path, recheck_path_tcp

if TYPE_CHECKING:  # pragma: no cover
    from planning.pybullet_checker import CollisionChecker

_PYBULLET_NAMES = {"CollisionChecker"}

__all__ = [
    "PLANNERS", "CollisionChecker", "IKResult", "PathCheck", "PlanFailure", "PlanResult",
    "Trajectory", "canonical_planner_name", "joint_step_for_tcp", "plan",
    "planner_names", "recheck_path", "recheck_path_tcp", "time_parameterize",
]


def __getattr__(name: str) -> Any:
    if name in _PYBULLET_NAMES:
        from planning import pybullet_checker

        return getattr(pybullet_checker, name)
    raise AttributeError(f"module 'planning' has no attribute {name!r}")
