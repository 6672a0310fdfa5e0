"""Generate ``workcell_robot.urdf`` and ``workcell_robot.srdf``: platform, lift, UR5e-class arm, hand.

The model is built as yourdfpy dataclasses and written with yourdfpy, then every number is rounded to
ten significant digits so that a rebuild is byte-for-byte equal to the committed files.

Kinematics and dimensions. Every number (the published UR5e DH rows and figures, the platform, lift,
bins and hand dimensions) and the DH maths live in :mod:`urdf.model`, which runtime code reads; this
module only builds the description from them.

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
from urdf.model import (
    ARM_MOUNT_XYZ_M,
    BIN_INNER_SIZE_M,
    BIN_MASS_KG,
    BIN_RACK_FLOOR_Z_M,
    BIN_RACK_SLOTS_XY_M,
    BIN_WALL_M,
    CAMERA_MASS_KG,
    CAMERA_RPY,
    CAMERA_SIZE_M,
    CAMERA_XYZ_M,
    CARRIAGE_MASS_KG,
    FINGER_DENSITY_KG_M3,
    FINGER_JOINT_EFFORT_NM,
    FINGER_JOINT_LIMITS_RAD,
    FINGER_JOINT_VELOCITY_RAD_S,
    FLANGE_RADIUS_M,
    FLANGE_THICKNESS_M,
    KNUCKLE_SIZE_M,
    LIFT_EFFORT_N,
    LIFT_ORIGIN_M,
    LIFT_TRAVEL_M,
    LIFT_VELOCITY_M_S,
    MAST_MASS_KG,
    MAST_SIZE_M,
    MAST_XY_M,
    PALM_DENSITY_KG_M3,
    PALM_RADIUS_M,
    PALM_THICKNESS_M,
    PHALANX_LENGTH_M,
    PHALANX_THICKNESS_M,
    PHALANX_WIDTH_M,
    PLATFORM_MASS_KG,
    PLATFORM_SIZE_M,
    POSITION_1_SPREAD_RAD,
    SPREAD_EFFORT_NM,
    SPREAD_RANGE_RAD,
    SPREAD_VELOCITY_RAD_S,
    TCP_OFFSET_M,
    TRACK_RADIUS_M,
    UR5E_BASE_MASS_KG,
    UR5E_DH,
    UR5E_JOINTS,
    UR5E_LIMIT_RAD,
    UR5E_LINKS,
    UR5E_MASS_KG,
    UR5E_TORQUE_NM,
    UR5E_VELOCITY_RAD_S,
    rpy_matrix,
    transform,
)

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
