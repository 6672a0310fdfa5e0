"""Generate ``workcell_robot.urdf`` and ``workcell_robot.srdf``: platform, lift, UR5e-class arm, hand.

The model is built as yourdfpy dataclasses and written with yourdfpy, then every number is rounded to
ten significant digits so that a rebuild is byte-for-byte equal to the committed files.

Kinematics. The arm's joint origins are the published UR5e standard-DH rows, split so that link ``k``'s
frame *is* DH frame ``k-1`` rotated by ``q_k``: joint ``k`` sits at ``Tz(d_{k-1}) Tx(a_{k-1})
Rx(alpha_{k-1})`` in its parent, its axis is ``z``, and the flange is ``Tz(d6)`` from the last link.
The URDF's forward kinematics therefore equals the DH product exactly (``workcell urdf check``
verifies it numerically). The arm base is mounted with a yaw of pi on the lift carriage so that at
``q = 0`` the arm stretches forward (+x), the direction the platform faces.

Mass properties. Every link's inertia is computed from its primitive collision shapes: each shape gets
a share of the link mass proportional to its volume, and the shapes' inertias are combined about the
composite centre of mass with the parallel-axis theorem. The six arm links carry the published UR5e
masses; the other links' masses come from an effective density per part (stated below).

Hand. A palm on the flange; finger 3 (the thumb) fixed at 180 deg on the palm; fingers 1 and 2 on
revolute "spread" joints about the palm normal through the palm centre (the circular track), whose
zero is finger position 1 (+-22 deg). Each finger: a knuckle block on the track, and three phalanges
(55 / 40 / 30 mm) whose joints close about the finger's tangential axis toward the palm axis.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from urdf import ROBOT_NAME, srdf_path, urdf_path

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
# modes the hand keeps the distal on a straight stop at 0 (``workcell.hand``).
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


# --- geometry and mass properties --------------------------------------------------------------------


@dataclass(frozen=True)
class Shape:
    """A primitive collision/visual shape in a link frame. ``size_m``: box (x, y, z), cylinder (r, l)."""

    kind: str  # "box" | "cylinder" | "sphere"
    size_m: tuple[float, ...]
    xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def volume_m3(self) -> float:
        if self.kind == "box":
            return float(np.prod(self.size_m))
        if self.kind == "cylinder":
            radius, length = self.size_m
            return math.pi * radius**2 * length
        (radius,) = self.size_m
        return 4.0 / 3.0 * math.pi * radius**3

    def inertia_about_centre(self, mass_kg: float) -> np.ndarray:
        """Inertia tensor (kg m^2) about the shape's centre, in the link frame."""
        if self.kind == "box":
            x, y, z = self.size_m
            local = np.diag([y * y + z * z, x * x + z * z, x * x + y * y]) * mass_kg / 12.0
        elif self.kind == "cylinder":
            r, length = self.size_m
            side = mass_kg * (3 * r * r + length * length) / 12.0
            local = np.diag([side, side, mass_kg * r * r / 2.0])
        else:
            (r,) = self.size_m
            local = np.eye(3) * 0.4 * mass_kg * r * r
        rotation = rpy_matrix(self.rpy_rad)
        return rotation @ local @ rotation.T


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


def mass_properties(shapes: Sequence[Shape], mass_kg: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass (link frame) and inertia about it, from shapes sharing the mass by volume."""
    volumes = np.array([s.volume_m3() for s in shapes])
    masses = mass_kg * volumes / volumes.sum()
    centres = np.array([s.xyz_m for s in shapes], dtype=float)
    com = (masses[:, None] * centres).sum(axis=0) / mass_kg
    inertia = np.zeros((3, 3))
    for shape, m, c in zip(shapes, masses, centres, strict=True):
        d = c - com
        inertia += shape.inertia_about_centre(m) + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return com, inertia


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


# --- building the yourdfpy model ---------------------------------------------------------------------


def _materials():
    from yourdfpy.urdf import Color, Material

    colours = {
        "platform_green": (0.18, 0.35, 0.20, 1.0),
        "steel_grey": (0.55, 0.57, 0.60, 1.0),
        "ur_blue": (0.35, 0.55, 0.75, 1.0),
        "joint_black": (0.12, 0.12, 0.13, 1.0),
        "palm_grey": (0.30, 0.30, 0.32, 1.0),
        "pad_orange": (0.90, 0.45, 0.10, 1.0),
        "bin_blue": (0.15, 0.30, 0.65, 1.0),
    }
    return {name: Material(name=name, color=Color(rgba=np.array(rgba))) for name, rgba in colours.items()}


class _Builder:
    """Collects links and joints; one call per link keeps geometry, mass and inertia together."""

    def __init__(self) -> None:
        self.materials = _materials()
        self.links: list = []
        self.joints: list = []

    def link(self, name: str, shapes: Sequence[Shape], mass_kg: float, material: str,
             collide: bool = True) -> None:
        from yourdfpy.urdf import Box, Collision, Cylinder, Geometry, Inertial, Link, Sphere, Visual

        def geometry(shape: Shape) -> Geometry:
            if shape.kind == "box":
                return Geometry(box=Box(size=np.array(shape.size_m)))
            if shape.kind == "cylinder":
                return Geometry(cylinder=Cylinder(radius=shape.size_m[0], length=shape.size_m[1]))
            return Geometry(sphere=Sphere(radius=shape.size_m[0]))

        com, inertia = mass_properties(shapes, mass_kg)
        visuals, collisions = [], []
        for i, shape in enumerate(shapes):
            origin = transform(shape.xyz_m, shape.rpy_rad)
            visuals.append(Visual(name=f"{name}_visual_{i}", origin=origin, geometry=geometry(shape),
                                  material=self.materials[material]))
            if collide:
                collisions.append(Collision(name=f"{name}_collision_{i}", origin=origin,
                                            geometry=geometry(shape)))
        self.links.append(Link(
            name=name,
            inertial=Inertial(origin=transform(com), mass=mass_kg, inertia=inertia),
            visuals=visuals,
            collisions=collisions,
        ))

    def joint(self, name: str, kind: str, parent: str, child: str, origin: np.ndarray,
              axis: Sequence[float] = (0.0, 0.0, 1.0), lower: float = 0.0, upper: float = 0.0,
              effort: float = 0.0, velocity: float = 0.0, damping: float = 0.0) -> None:
        from yourdfpy.urdf import Dynamics, Joint, Limit

        movable = kind != "fixed"
        self.joints.append(Joint(
            name=name, type=kind, parent=parent, child=child, origin=origin,
            axis=np.array(axis, dtype=float) if movable else None,
            limit=Limit(effort=effort, velocity=velocity, lower=lower, upper=upper) if movable else None,
            dynamics=Dynamics(damping=damping, friction=0.0) if movable else None,
        ))


def _density_mass(shapes: Iterable[Shape], density_kg_m3: float) -> float:
    return density_kg_m3 * sum(s.volume_m3() for s in shapes)


def _build_platform_and_lift(b: _Builder) -> None:
    px, py, pz = PLATFORM_SIZE_M
    b.link("base_link", [Shape("box", PLATFORM_SIZE_M, (0.0, 0.0, pz / 2))], PLATFORM_MASS_KG, "platform_green")
    mx, my, mz = MAST_SIZE_M
    b.link("lift_mast", [Shape("box", MAST_SIZE_M, (0.0, 0.0, mz / 2))], MAST_MASS_KG, "steel_grey")
    b.joint("lift_mast_joint", "fixed", "base_link", "lift_mast", transform((*MAST_XY_M, pz)))
    b.link("lift_carriage", [Shape("box", (0.24, 0.26, 0.08), (0.05, 0.0, -0.04))], CARRIAGE_MASS_KG, "steel_grey")
    b.joint("lift_joint", "prismatic", "lift_mast", "lift_carriage", transform(LIFT_ORIGIN_M),
            axis=(0.0, 0.0, 1.0), lower=0.0, upper=LIFT_TRAVEL_M, effort=LIFT_EFFORT_N,
            velocity=LIFT_VELOCITY_M_S, damping=50.0)


def bin_shapes() -> list[Shape]:
    """An open-top bin in its floor frame: a floor and four walls."""
    ix, iy, h = BIN_INNER_SIZE_M
    t = BIN_WALL_M
    return [
        Shape("box", (ix + 2 * t, iy + 2 * t, t), (0.0, 0.0, -t / 2)),
        Shape("box", (t, iy + 2 * t, h), (ix / 2 + t / 2, 0.0, h / 2)),
        Shape("box", (t, iy + 2 * t, h), (-ix / 2 - t / 2, 0.0, h / 2)),
        Shape("box", (ix, t, h), (0.0, iy / 2 + t / 2, h / 2)),
        Shape("box", (ix, t, h), (0.0, -iy / 2 - t / 2, h / 2)),
    ]


def _build_bin_rack(b: _Builder) -> None:
    for k, (x, y) in enumerate(BIN_RACK_SLOTS_XY_M, start=1):
        b.link(f"bin_{k}", bin_shapes(), BIN_MASS_KG, "bin_blue")
        b.joint(f"bin_{k}_joint", "fixed", "lift_carriage", f"bin_{k}", transform((x, y, BIN_RACK_FLOOR_Z_M)))


def _build_arm(b: _Builder) -> None:
    b.link("arm_base_link", [Shape("cylinder", (0.075, 0.086), (0.0, 0.0, 0.043))], UR5E_BASE_MASS_KG, "joint_black")
    b.joint("arm_mount_joint", "fixed", "lift_carriage", "arm_base_link",
            transform(ARM_MOUNT_XYZ_M, (0.0, 0.0, math.pi)))
    dh = UR5E_DH
    shapes: dict[str, list[Shape]] = {
        # link frames are DH frames k-1 rotated by q_k (see the module docstring)
        "shoulder_link": [Shape("cylinder", (0.060, 0.136), (0.0, 0.0, 0.154))],
        "upper_arm_link": [
            Shape("cylinder", (0.060, 0.150), (0.0, 0.0, 0.075)),  # shoulder housing on the joint-2 axis
            Shape("cylinder", (0.054, 0.425), (-0.2125, 0.0, 0.138), (0.0, math.pi / 2, 0.0)),
        ],
        "forearm_link": [
            Shape("cylinder", (0.050, 0.130), (0.0, 0.0, 0.072)),  # elbow housing on the joint-3 axis
            Shape("cylinder", (0.040, 0.3922 - 0.05), (-0.2211, 0.0, 0.007), (0.0, math.pi / 2, 0.0)),
        ],
        "wrist_1_link": [Shape("cylinder", (0.0425, 0.120), (0.0, 0.0, 0.090))],
        "wrist_2_link": [Shape("cylinder", (0.0425, 0.110), (0.0, 0.0, 0.065))],
        "wrist_3_link": [Shape("cylinder", (0.0375, 0.050), (0.0, 0.0, 0.070))],
    }
    materials = ("joint_black", "ur_blue", "ur_blue", "joint_black", "joint_black", "joint_black")
    parent = "arm_base_link"
    for k, (joint, link) in enumerate(zip(UR5E_JOINTS, UR5E_LINKS, strict=True)):
        if k == 0:
            origin = np.eye(4)
        else:
            row = dh[k - 1]
            origin = transform((row.a_m, 0.0, row.d_m), (row.alpha_rad, 0.0, 0.0))
        b.link(link, shapes[link], UR5E_MASS_KG[k], materials[k])
        b.joint(joint, "revolute", parent, link, origin, lower=-UR5E_LIMIT_RAD[k], upper=UR5E_LIMIT_RAD[k],
                effort=UR5E_TORQUE_NM[k], velocity=UR5E_VELOCITY_RAD_S, damping=0.5)
        parent = link
    flange = [Shape("cylinder", (FLANGE_RADIUS_M, FLANGE_THICKNESS_M), (0.0, 0.0, -FLANGE_THICKNESS_M / 2))]
    b.link("flange", flange, _density_mass(flange, 2700.0), "steel_grey", collide=False)
    b.joint("flange_joint", "fixed", "wrist_3_link", "flange", transform((0.0, 0.0, dh[5].d_m)))


def _build_hand(b: _Builder) -> None:
    palm = [Shape("cylinder", (PALM_RADIUS_M, PALM_THICKNESS_M), (0.0, 0.0, -PALM_THICKNESS_M / 2))]
    b.link("palm", palm, _density_mass(palm, PALM_DENSITY_KG_M3), "palm_grey")
    b.joint("palm_joint", "fixed", "flange", "palm", transform((0.0, 0.0, PALM_THICKNESS_M)))
    b.link("tcp", [Shape("sphere", (0.002,))], 0.001, "pad_orange", collide=False)
    b.joint("tcp_joint", "fixed", "palm", "tcp", transform((0.0, 0.0, TCP_OFFSET_M)))
    camera = [Shape("box", CAMERA_SIZE_M, (0.0, 0.0, -CAMERA_SIZE_M[2] / 2))]
    b.link("wrist_camera_optical", camera, CAMERA_MASS_KG, "joint_black")
    b.joint("wrist_camera_joint", "fixed", "palm", "wrist_camera_optical", transform(CAMERA_XYZ_M, CAMERA_RPY))

    kx, ky, kz = KNUCKLE_SIZE_M
    knuckle = [Shape("box", KNUCKLE_SIZE_M, (TRACK_RADIUS_M, 0.0, kz / 2))]
    lo, hi = SPREAD_RANGE_RAD
    for finger in (1, 2, 3):
        base = f"finger_{finger}_base"
        b.link(base, knuckle, _density_mass(knuckle, 2700.0), "palm_grey")
        if finger == 3:  # the thumb: fixed at 180 deg
            b.joint("finger_3_base_joint", "fixed", "palm", base, transform(rpy=(0.0, 0.0, math.pi)))
        else:
            sign = 1.0 if finger == 1 else -1.0
            lower, upper = (lo, hi) if finger == 1 else (-hi, -lo)
            b.joint(f"finger_{finger}_spread_joint", "revolute", "palm", base,
                    transform(rpy=(0.0, 0.0, sign * POSITION_1_SPREAD_RAD)), axis=(0.0, 0.0, 1.0),
                    lower=lower, upper=upper, effort=SPREAD_EFFORT_NM, velocity=SPREAD_VELOCITY_RAD_S,
                    damping=0.05)
        parent = base
        # joint 1 at the knuckle top; finger frame x points at the palm axis, closing is +y rotation
        origins = [transform((TRACK_RADIUS_M, 0.0, kz), (0.0, 0.0, math.pi))]
        origins += [transform((0.0, 0.0, length)) for length in PHALANX_LENGTH_M[:2]]
        for k, length in enumerate(PHALANX_LENGTH_M):
            link = f"finger_{finger}_link_{k + 1}"
            shape = [Shape("box", (PHALANX_THICKNESS_M, PHALANX_WIDTH_M, length), (0.0, 0.0, length / 2))]
            b.link(link, shape, _density_mass(shape, FINGER_DENSITY_KG_M3), "pad_orange")
            lower, upper = FINGER_JOINT_LIMITS_RAD[k]
            b.joint(f"finger_{finger}_joint_{k + 1}", "revolute", parent, link, origins[k], axis=(0.0, 1.0, 0.0),
                    lower=lower, upper=upper, effort=FINGER_JOINT_EFFORT_NM[k],
                    velocity=FINGER_JOINT_VELOCITY_RAD_S, damping=0.002)
            parent = link


def build_robot():
    """The whole robot as a yourdfpy ``Robot``."""
    from yourdfpy.urdf import Robot

    b = _Builder()
    _build_platform_and_lift(b)
    _build_bin_rack(b)
    _build_arm(b)
    _build_hand(b)
    return Robot(name=ROBOT_NAME, links=b.links, joints=b.joints, materials=list(b.materials.values()))


# --- self-collision pairs ------------------------------------------------------------------------------


class DisabledPair(NamedTuple):
    link_1: str
    link_2: str
    reason: str


def disabled_pairs(robot) -> list[DisabledPair]:
    """Link pairs whose collisions are ignored: adjacent links, and pairs that can never meet.

    "Adjacent": joined by a joint, or both fixed to the same rigid body (fixed joints collapse).
    "Never": a link and every link two movable joints away that physically cannot reach it
    (the knuckles, phalanges and palm of one finger; the wrist bodies and the hand) - the same
    judgement MoveIt's setup assistant makes by sampling, written out here for this geometry.
    """
    parent_of = {j.child: (j.parent, j.type) for j in robot.joints}

    def rigid_root(link: str) -> str:
        while link in parent_of and parent_of[link][1] == "fixed":
            link = parent_of[link][0]
        return link

    links = [lk.name for lk in robot.links if lk.collisions]
    pairs: dict[tuple[str, str], str] = {}

    def add(a: str, b: str, reason: str) -> None:
        if a == b or a not in links or b not in links:
            return
        key = tuple(sorted((a, b)))
        pairs.setdefault(key, reason)

    for joint in robot.joints:
        add(joint.parent, joint.child, "Adjacent")
        add(rigid_root(joint.parent), joint.child, "Adjacent")
    for a in links:
        for c in links:
            if a < c and rigid_root(a) == rigid_root(c):
                add(a, c, "Adjacent")
    # within one finger, and finger bases against the palm and its neighbours
    hand_parts = ["palm", "wrist_camera_optical"] + [
        f"finger_{f}_{part}" for f in (1, 2, 3) for part in ("base", "link_1", "link_2", "link_3")
    ]
    for f in (1, 2, 3):
        chain = [f"finger_{f}_base", f"finger_{f}_link_1", f"finger_{f}_link_2", f"finger_{f}_link_3"]
        for i, a in enumerate(chain):
            for c in chain[i + 1:]:
                add(a, c, "Never")
            add("palm", a, "Adjacent" if a.endswith("base") else "Never")
    for a in ("finger_1_base", "finger_2_base", "finger_3_base"):
        for c in ("finger_1_base", "finger_2_base", "finger_3_base"):
            add(a, c, "Never")  # the track keeps the knuckles apart
    # the wrist bodies sit behind the palm: the fingers cannot bend back to them
    for wrist in ("wrist_3_link", "wrist_2_link"):
        for part in hand_parts:
            add(wrist, part, "Never")
    add("wrist_1_link", "wrist_3_link", "Never")
    # not ("wrist_1_link", "palm"): with wrist 2 folded the palm's back reaches wrist 1 (up to 9 mm deep
    # on a wrist-2 x wrist-3 grid); the planner must see it
    add("shoulder_link", "lift_carriage", "Adjacent")
    add("lift_mast", "arm_base_link", "Adjacent")
    add("lift_mast", "shoulder_link", "Never")
    add("base_link", "lift_carriage", "Never")
    return [DisabledPair(a, c, reason) for (a, c), reason in sorted(pairs.items())]


def srdf_text(robot) -> str:
    arm_joints = ("lift_joint",) + UR5E_JOINTS
    hand_joints = [f"finger_{f}_spread_joint" for f in (1, 2)] + [
        f"finger_{f}_joint_{k}" for f in (1, 2, 3) for k in (1, 2, 3)
    ]
    lines = [
        '<?xml version="1.0" encoding="utf-8"?>',
        "<!-- Generated by urdf/generate.py (workcell urdf build); do not edit by hand. -->",
        f'<robot name="{ROBOT_NAME}">',
        '  <group name="arm">',
        *[f'    <joint name="{j}"/>' for j in arm_joints],
        "  </group>",
        '  <group name="hand">',
        *[f'    <joint name="{j}"/>' for j in hand_joints],
        "  </group>",
        '  <end_effector name="hand" parent_link="flange" group="hand" parent_group="arm"/>',
    ]
    for pair in disabled_pairs(robot):
        lines.append(f'  <disable_collisions link1="{pair.link_1}" link2="{pair.link_2}" reason="{pair.reason}"/>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


# --- writing -------------------------------------------------------------------------------------------

_NUMERIC_ATTRIBUTES = {"xyz", "rpy", "size", "radius", "length", "value", "ixx", "ixy", "ixz", "iyy", "iyz",
                       "izz", "effort", "velocity", "lower", "upper", "damping", "friction", "rgba"}


def _tidy_number(text: str) -> str:
    value = float(text)
    if abs(value) < 1e-12:
        value = 0.0
    return f"{value:.10g}"


def urdf_text(robot) -> str:
    """Serialise with yourdfpy, then round numbers so the text is stable and readable."""
    from lxml import etree
    from yourdfpy import URDF

    model = URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    root = model.write_xml().getroot()
    for element in root.iter():
        for key, value in list(element.attrib.items()):
            if key in _NUMERIC_ATTRIBUTES:
                try:
                    element.set(key, " ".join(_tidy_number(v) for v in value.split()))
                except ValueError:
                    pass
    root.insert(0, etree.Comment(" Generated by urdf/generate.py (workcell urdf build); do not edit by hand. "))
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="utf-8").decode()


def build(out_dir: Path | None = None) -> tuple[Path, Path]:
    """Write the URDF and SRDF (into ``out_dir``, default: this package) and return their paths."""
    robot = build_robot()
    target_urdf = urdf_path() if out_dir is None else Path(out_dir) / urdf_path().name
    target_srdf = srdf_path() if out_dir is None else Path(out_dir) / srdf_path().name
    target_urdf.parent.mkdir(parents=True, exist_ok=True)
    target_urdf.write_text(urdf_text(robot))
    target_srdf.write_text(srdf_text(robot))
    return target_urdf, target_srdf


if __name__ == "__main__":
    for path in build():
        print(path)
