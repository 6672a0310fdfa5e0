"""The hand as data: its tendon drive's parameters, what a close reports, and the six grasp configurations: which track position fingers 1 and 2 take, pinch or
envelop or pull, which fingers close, and where each configuration holds an object in the palm frame.
No simulator here: the :class:`~workcell.robot.hand.Hand` drives these shapes, the grasp poses and the
grasp lab place objects by them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from urdf.model import KNUCKLE_SIZE_M, PHALANX_LENGTH_M, PHALANX_THICKNESS_M, TRACK_RADIUS_M

FINGERS = (1, 2, 3)
PHALANGES = ("proximal", "middle", "distal")
PINCH, ENVELOP, PULL = "pinch", "envelop", "pull"


@dataclass(frozen=True)
class ConfigurationSpec:
    """One of the paper's six grasp configurations."""

    number: int
    name: str
    finger_position: int
    """Track position 1-4 of fingers 1 and 2 (see ``FINGER_POSITIONS_DEG``)."""
    mode: str
    """``pinch``: tips meet, middle and distal held straight; ``envelop``/``pull``: every phalanx closes."""
    active_fingers: tuple[int, ...]
    """The fingers whose actuator closes; the others stay open."""


CONFIGURATIONS: dict[int, ConfigurationSpec] = {
    1: ConfigurationSpec(1, "three-finger parallel pinch", 1, PINCH, FINGERS),
    2: ConfigurationSpec(2, "three-finger parallel envelop", 1, ENVELOP, FINGERS),
    3: ConfigurationSpec(3, "three-finger centripetal pinch", 2, PINCH, FINGERS),
    4: ConfigurationSpec(4, "three-finger centripetal envelop", 2, ENVELOP, FINGERS),
    5: ConfigurationSpec(5, "two-finger pinch, one finger free", 3, PINCH, (1, 3)),
    6: ConfigurationSpec(6, "three-finger parallel pull, all on one side", 4, PULL, FINGERS),
}

# Angle of fingers 1 and 2 on the track, about the palm normal from the palm x axis; the thumb (finger 3)
# is fixed at 180 deg. 1: side by side opposite the thumb; 2: 120 deg apart; 3: finger 1 opposite the
# thumb, finger 2 out of the way; 4: both beside the thumb, all three on one side.
FINGER_POSITIONS_DEG: dict[int, tuple[float, float]] = {
    1: (22.0, -22.0),
    2: (60.0, -60.0),
    3: (0.0, -90.0),
    4: (155.0, -155.0),
}


def spec_of(configuration: int) -> ConfigurationSpec:
    try:
        return CONFIGURATIONS[int(configuration)]
    except (KeyError, ValueError, TypeError):
        raise ValueError(f"configuration must be 1-6, got {configuration!r}") from None


def release_configuration(configuration: int) -> int:
    """The shape to open the hand further to when a fruit stays wedged in it after a release: the
    envelop configuration (its proximal phalanges splay out 0.3 rad: each fingertip of the 12.5 cm
    fingers moves out 3.7 cm) nearest on the track to ``configuration``'s fingers 1 and 2, other than
    itself. Swinging fingers 1 and 2 round to the thumb's side instead (configuration 6) pressed a
    fruit lying between the middle phalanges harder against the thumb."""
    here = FINGER_POSITIONS_DEG[spec_of(configuration).finger_position]

    def travel_deg(spec: ConfigurationSpec) -> float:
        there = FINGER_POSITIONS_DEG[spec.finger_position]
        return sum(abs(a - b) for a, b in zip(here, there, strict=True))

    envelops = [s for s in CONFIGURATIONS.values() if s.mode == ENVELOP and s.number != int(configuration)]
    return min(envelops, key=lambda s: (travel_deg(s), s.number)).number


@dataclass(frozen=True)
class TendonModel:
    """Parameters of one finger's tendon drive (the same for all three fingers)."""

    moment_arm_m: tuple[float, float, float] = (0.010, 0.005, 0.0025)
    """Pulley radius at the proximal, middle and distal joint. Falling toward the tip so that, with all
    three phalanges touching, the proximal still presses (a finger whose outer pulleys are as large as
    the inner one lifts its proximal phalanx off the object: the ejection effect of underactuated fingers)."""
    preload_nm: tuple[float, float, float] = (0.0, 0.03, 0.02)
    """Return-spring preload: the middle and distal joints wait until the tension overcomes it."""
    spring_nm_per_rad: tuple[float, float, float] = (0.02, 0.01, 0.01)
    """Return-spring stiffness (weak against the grip torques, so it costs little grip force)."""
    winding_speed_m_s: float = 0.03
    """The motor's speed loop: the tendon is wound at this speed while the tension is below the cap."""
    tension_gain_n_per_m: float = 30000.0
    """Speed-loop integral gain: tension rises by this much per metre of tendon lag (stalled: ~900 N/s)."""
    joint_speed_limit_rad_s: float = 6.0
    """No joint closes faster than this."""
    reference_lever_m: float = 0.03
    """Grip force ``F`` means tension ``F * lever / r_1``: the force of a finger pressing with its
    proximal phalanx alone, at 30 mm from the joint (about the middle of the proximal pad)."""
    settle_tendon_speed_m_s: float = 0.0005
    """``close`` has settled once every active tendon is wound slower than this (the proximal turning at
    0.05 rad/s) ..."""
    settle_steps: int = 12
    """... for this many consecutive physics steps (50 ms at 240 Hz) with every tendon at its cap. The
    motor's encoder is all a tendon hand knows (the Robotiq 3F reports "object detected" from its motors
    alone), so the stall is judged on the tendon, not on the joints: a finger still rolling its middle
    phalanx off the object while the distal curls (tendon length constant) has stalled for the motor."""


class GraspState(NamedTuple):
    """What ``close`` reports: whether the fingers came to rest, and where."""

    configuration: int
    settled: bool
    closing_time_s: float
    tension_n: float
    finger_q_rad: dict[int, tuple[float, float, float]]


# --- where a configuration holds an object --------------------------------------------------------


def _extents_m(shape: str, size_m: Sequence[float]) -> tuple[float, float]:
    """Half-extent of the object along the approach axis and toward the fingers (palm x)."""
    if shape == "sphere":
        return size_m[0] / 2, size_m[0] / 2
    if shape == "cylinder":  # axis along the palm y: across the fingers' closing planes
        return size_m[0] / 2, size_m[0] / 2
    return size_m[0] / 2, size_m[1] / 2  # ellipsoid/box: (approach, across, width)


def _pinch_depth_m(half_width_m: float) -> float:
    """Palm-frame depth where the pinch fingers' distal pads meet an object of this half-width.

    In pinch the middle joint is straight and the linkage holds the distal parallel to the approach
    axis, so the distal pad's inner face lies at ``TRACK - (l1 + l2) sin(q1) - t/2`` from the palm axis;
    the object goes at the pad's middle, where that face touches it."""
    reach_m = PHALANX_LENGTH_M[0] + PHALANX_LENGTH_M[1]
    half_t = PHALANX_THICKNESS_M / 2
    sin_q1 = float(np.clip((TRACK_RADIUS_M - half_t - half_width_m) / reach_m, 0.0, 1.0))
    return KNUCKLE_SIZE_M[2] + reach_m * math.sqrt(1.0 - sin_q1**2) + PHALANX_LENGTH_M[2] / 2


def object_position_in_palm_m(configuration: int, shape: str, size_m: Sequence[float]) -> np.ndarray:
    """Where the object's centre goes in the palm frame (z = approach, x toward fingers 1/2)."""
    mode = CONFIGURATIONS[configuration].mode
    depth, half_width = _extents_m(shape, size_m)
    if mode == ENVELOP:
        return np.array([0.0, 0.0, depth + 0.004])
    if mode == PINCH:
        return np.array([0.0, 0.0, _pinch_depth_m(half_width)])
    # PULL: inside the hook of the three fingers lined up on the -x side: beside the straight proximal
    # phalanges, just below the middle joints, so that the curled middle and distal close over it and a
    # pull along the approach presses it up into the middle phalanges rather than toward the palm
    x = -(TRACK_RADIUS_M - PHALANX_THICKNESS_M / 2 - half_width - 0.009)  # clear of the fingers at +-155 deg
    z = KNUCKLE_SIZE_M[2] + PHALANX_LENGTH_M[0] - PHALANX_THICKNESS_M / 2 - half_width - 0.003
    return np.array([x, 0.0, z])
