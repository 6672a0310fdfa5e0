"""The robot's numbers: its dimensions, the published UR5e figures, and its kinematics (the DH model).

This is what runtime code reads about the robot (the hand's track and phalanges, the palm, the TCP offset,
the bins, the DH forward kinematics). The generator, :mod:`urdf.generate`, builds the URDF and SRDF from
these numbers; nothing at run time imports the generator (MuJoCo Menagerie's rule: runtime code reads the
model, not the program that generated it).

Kinematics. The arm's joint origins are the published UR5e standard-DH rows, split so that link ``k``'s
frame *is* DH frame ``k-1`` rotated by ``q_k``: joint ``k`` sits at ``Tz(d_{k-1}) Tx(a_{k-1})
Rx(alpha_{k-1})`` in its parent, its axis is ``z``, and the flange is ``Tz(d6)`` from the last link.
The URDF's forward kinematics therefore equals the DH product exactly (``workcell urdf check``
verifies it numerically). The arm base is mounted with a yaw of pi on the lift carriage so that at
``q = 0`` the arm stretches forward (+x), the direction the platform faces.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

# --- published UR5e figures (Universal Robots, "DH parameters for calculations of kinematics") ------


class DHRow(NamedTuple):
    """One standard Denavit-Hartenberg row: T = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""

    d_m: float
    a_m: float
    alpha_rad: float


UR5E_DH: tuple[DHRow, ...] = (
    DHRow(0.1625, 0.0, math.pi / 2),
    DHRow(0.0, -0.425, 0.0),
    DHRow(0.0, -0.3922, 0.0),
    DHRow(0.1333, 0.0, math.pi / 2),
    DHRow(0.0997, 0.0, -math.pi / 2),
    DHRow(0.0996, 0.0, 0.0),
)
UR5E_JOINTS = (
    "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
    "wrist_1_joint", "wrist_2_joint", "wrist_3_joint",
)
UR5E_LINKS = ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")
UR5E_MASS_KG = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)
UR5E_TORQUE_NM = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
UR5E_VELOCITY_RAD_S = math.radians(180.0)
UR5E_LIMIT_RAD = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)
UR5E_BASE_MASS_KG = 4.0  # the UR5e base casting (datasheet total 20.6 kg minus the six links)

# --- platform and lift -------------------------------------------------------------------------------

PLATFORM_SIZE_M = (1.0, 0.8, 0.3)
PLATFORM_MASS_KG = 250.0
MAST_XY_M = (0.0, 0.0)  # the mast stands at the platform centre
MAST_SIZE_M = (0.16, 0.16, 3.0)
MAST_MASS_KG = 45.0
LIFT_ORIGIN_M = (0.13, 0.0, 0.10)  # carriage frame at q=0, in the mast frame (mast frame on the deck)
LIFT_TRAVEL_M = 2.6  # arm base from 0.40 m to 3.00 m above the ground
LIFT_EFFORT_N = 3000.0
LIFT_VELOCITY_M_S = 1.0  # a belt-driven mast lift (platform harvesters run 0.5-1 m/s)
CARRIAGE_MASS_KG = 12.0
ARM_MOUNT_XYZ_M = (0.08, 0.0, 0.0)  # arm base on the carriage top

# The grading rack: four open bins riding the lift carriage, two each side of the arm, so a picked fruit
# is dropped at the height it was picked (the carriage-mounted catch bins of platform harvesters) instead
# of the lift travelling back down for every fruit. Slot k is link ``bin_k``; its frame is the centre
# of the bin's floor, z up. Positions in the carriage frame (x forward, y left; the carriage frame is
# 0.13 m ahead of the mast, its origin on the carriage top where the arm base sits): the bins hang
# behind and beside the arm base, clear of the platform deck and of the camera mast at y = -0.55 m.
BIN_RACK_SLOTS_XY_M = ((-0.41, 0.52), (-0.19, 0.52), (-0.41, -0.52), (-0.19, -0.52))
BIN_RACK_FLOOR_Z_M = -0.25  # hanging beside the deck (which is 0.8 m wide), below the shoulder: an easy drop
BIN_INNER_SIZE_M = (0.19, 0.19, 0.13)  # inside length, width, wall height
BIN_WALL_M = 0.008
BIN_MASS_KG = 0.9

# --- hand --------------------------------------------------------------------------------------------

PALM_RADIUS_M = 0.068
PALM_THICKNESS_M = 0.04
PALM_DENSITY_KG_M3 = 2700.0  # aluminium housing with the four motors inside
TRACK_RADIUS_M = 0.055  # finger knuckles ride on this circle
KNUCKLE_SIZE_M = (0.022, 0.020, 0.018)  # radial, tangential, height
PHALANX_LENGTH_M = (0.055, 0.040, 0.030)
PHALANX_THICKNESS_M = 0.016  # along the closing direction (the pad is the inner face)
PHALANX_WIDTH_M = 0.018
FINGER_DENSITY_KG_M3 = 1800.0  # aluminium shell, rubber pad, hollow core
POSITION_1_SPREAD_RAD = math.radians(22.0)
SPREAD_RANGE_RAD = (math.radians(-22.0), math.radians(133.0))  # finger 1; finger 2 is the mirror
# The distal joint may bend back past straight (0) by 31.5 deg: the pinch linkage holds the distal pad
# parallel to the approach axis (q3 = -q1), down to fingertips touching at q1 ~ 29.6 deg. In the other
# modes the hand keeps the distal on a straight stop at 0 (``workcell.robot.hand``).
FINGER_JOINT_LIMITS_RAD = ((-0.35, 1.75), (0.0, 1.75), (-0.55, 1.40))
FINGER_JOINT_EFFORT_NM = (4.0, 3.0, 2.0)
FINGER_JOINT_VELOCITY_RAD_S = 4.0
SPREAD_EFFORT_NM = 3.0
SPREAD_VELOCITY_RAD_S = 2.0
TCP_OFFSET_M = 0.05  # grasp centre in front of the palm face (an apple's centre when it touches the palm)
CAMERA_XYZ_M = (0.0, -0.082, 0.0)  # on the palm rim at -90 deg, lens in the palm-face plane
CAMERA_RPY = (-0.21, 0.0, 0.0)  # turned 12 deg toward the grasp axis: the target at the pre-grasp pose (~0.18 m
# ahead, 8.2 cm off a parallel camera's axis) was cut by the bottom border of the image; tilted, it is whole
CAMERA_SIZE_M = (0.030, 0.024, 0.025)
CAMERA_MASS_KG = 0.03
FLANGE_RADIUS_M = 0.0315
FLANGE_THICKNESS_M = 0.006


# --- frames and kinematics ---------------------------------------------------------------------------


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def transform(xyz: Sequence[float] = (0.0, 0.0, 0.0), rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(rpy)
    out[:3, 3] = xyz
    return out


def dh_transform(row: DHRow, theta_rad: float) -> np.ndarray:
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = math.cos(theta_rad), math.sin(theta_rad)
    ca, sa = math.cos(row.alpha_rad), math.sin(row.alpha_rad)
    return np.array([
        [ct, -st * ca, st * sa, row.a_m * ct],
        [st, ct * ca, -ct * sa, row.a_m * st],
        [0.0, sa, ca, row.d_m],
        [0.0, 0.0, 0.0, 1.0],
    ])


def arm_base_from_flange_dh(q_arm_rad: Sequence[float]) -> np.ndarray:
    """The published UR5e DH model: arm base (DH frame 0) to flange (tool0)."""
    out = np.eye(4)
    for row, theta in zip(UR5E_DH, q_arm_rad, strict=True):
        out = out @ dh_transform(row, theta)
    return out


def base_link_from_arm_base(lift_m: float) -> np.ndarray:
    """Platform base to the arm's DH base frame for a lift position (mast, lift, carriage mount, yaw pi)."""
    xyz = (
        MAST_XY_M[0] + LIFT_ORIGIN_M[0] + ARM_MOUNT_XYZ_M[0],
        MAST_XY_M[1] + LIFT_ORIGIN_M[1] + ARM_MOUNT_XYZ_M[1],
        PLATFORM_SIZE_M[2] + LIFT_ORIGIN_M[2] + lift_m + ARM_MOUNT_XYZ_M[2],
    )
    return transform(xyz, (0.0, 0.0, math.pi))
