"""The grasp lab: one configuration of the hand on one free object, then gravity and a pull.

The robot stands at the origin in its "ready" keyframe (hand horizontal, approaching +x, thumb below).
The object is placed in front of the open hand where that configuration takes it (against the palm for
an envelop, between the fingertips for a pinch, inside the finger hook for a pull) and held there by a
weak fixed constraint, as a stem would hold a fruit, while the hand preshapes and closes. Then the
constraint is removed: gravity acts for ``settle_s``, and a pull along the approach axis (away from the
palm) ramps up and is held for ``pull_s``. The result says whether the object stayed in the hand, which
phalanges touch it, the largest contact force, the slip, and whether the simulation stayed sane.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from workcell.core.errors import InputError
from workcell.core.rotations import quaternion_from_matrix
from workcell.core.sim import Simulation
from workcell.robot.arm import Robot
from workcell.robot.configurations import CONFIGURATIONS, FINGERS, PHALANGES, PULL, object_position_in_palm_m
from workcell.robot.hand import DEFAULT_GRIP_FORCE_N

log = logging.getLogger(__name__)

SHAPES = ("sphere", "ellipsoid", "cylinder", "box")
SIZE_COUNT = {"sphere": 1, "ellipsoid": 3, "cylinder": 2, "box": 3}
SIZE_MEANING = {
    "sphere": "diameter",
    "ellipsoid": "three diameters (approach, across, along the fingers' width)",
    "cylinder": "diameter,length",
    "box": "three edge lengths",
}
MAX_OBJECT_SIZE_M = 0.30  # nothing larger than this fits in front of the palm at all
MIN_OBJECT_SIZE_M = 0.003
OBJECT_LATERAL_FRICTION = 0.8  # fruit skin; pybullet multiplies it by the pad's 1.0
HOLD_CONSTRAINT_FORCE_N = 20.0
HELD_SLIP_LIMIT_M = 0.02
LAUNCH_SPEED_LIMIT_M_S = 1.0
CONTACT_THRESHOLD_N = 0.05


@dataclass(frozen=True)
class GraspRequest:
    """One grasp-lab trial."""

    configuration: int
    shape: str
    size_m: tuple[float, ...]
    """sphere: diameter; ellipsoid/box: three extents (approach, across, width); cylinder: diameter, length."""
    mass_kg: float = 0.2
    pull_n: float = 0.0
    force_n: float = DEFAULT_GRIP_FORCE_N
    settle_s: float = 0.5
    pull_s: float = 1.0

    def validated(self, source: str = "grasp") -> GraspRequest:
        """Check every field; raise InputError naming the field and the problem."""
        if self.configuration not in CONFIGURATIONS:
            raise InputError(source, "configuration", f"{self.configuration!r} is not a configuration; choose 1-6")
        if self.shape not in SHAPES:
            raise InputError(source, "object", f"unknown shape {self.shape!r}; choose one of {', '.join(SHAPES)}")
        sizes = tuple(self.size_m)
        if len(sizes) != SIZE_COUNT[self.shape]:
            raise InputError(source, "size", f"a {self.shape} takes {SIZE_COUNT[self.shape]} size(s) "
                                             f"({SIZE_MEANING[self.shape]}), got {len(sizes)}")
        for value in sizes:
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise InputError(source, "size", f"{value!r} is not a finite size in metres")
            if not MIN_OBJECT_SIZE_M <= value <= MAX_OBJECT_SIZE_M:
                raise InputError(source, "size", f"{value} m is outside what the hand can hold "
                                                 f"({MIN_OBJECT_SIZE_M}-{MAX_OBJECT_SIZE_M} m)")
        for name, value, low in (("mass", self.mass_kg, 0.0), ("pull", self.pull_n, -1e-300),
                                 ("force", self.force_n, 0.0)):
            if not (isinstance(value, int | float) and math.isfinite(value)) or value <= low:
                raise InputError(source, name, f"{value!r} must be a finite number > 0" if low == 0.0
                                 else f"{value!r} must be a finite number >= 0")
        if self.force_n > 60.0:
            raise InputError(source, "force", f"{self.force_n} N exceeds the hand's rated 60 N grip")
        return GraspRequest(self.configuration, self.shape, tuple(float(v) for v in sizes), float(self.mass_kg),
                            float(self.pull_n), float(self.force_n), self.settle_s, self.pull_s)


@dataclass
class GraspResult:
    """What a trial found (all SI; forces are contact normal forces)."""

    request: GraspRequest
    held: bool
    slip_m: float
    contacts: dict[int, dict[str, float]]
    max_contact_force_n: float
    palm_contact_n: float
    preshape_ok: bool
    closed_settled: bool
    closing_time_s: float
    max_joint_limit_violation_deg: float
    max_object_speed_m_s: float
    sim_time_s: float
    finger_q_rad: dict[int, tuple[float, float, float]]
    notes: list[str] = field(default_factory=list)

    @property
    def stable(self) -> bool:
        return self.max_joint_limit_violation_deg <= 1.0 and self.max_object_speed_m_s <= LAUNCH_SPEED_LIMIT_M_S

    def phalanges_touching(self) -> dict[int, list[str]]:
        return {f: [ph for ph in PHALANGES if self.contacts[f][ph] > CONTACT_THRESHOLD_N] for f in FINGERS}

    def to_json(self) -> dict:
        spec = CONFIGURATIONS[self.request.configuration]
        touching = self.phalanges_touching()
        return {
            "configuration": spec.number,
            "configuration_name": spec.name,
            "mode": spec.mode,
            "finger_position": spec.finger_position,
            "object": {"shape": self.request.shape, "size_m": list(self.request.size_m),
                       "mass_kg": self.request.mass_kg},
            "pull_n": self.request.pull_n,
            "grip_force_n": self.request.force_n,
            "held": self.held,
            "contacts": {f"finger_{f}": {ph: self.contacts[f][ph] for ph in PHALANGES} for f in FINGERS},
            "phalanges_touching": {f"finger_{f}": touching[f] for f in FINGERS},
            "palm_contact_n": self.palm_contact_n,
            "max_contact_force_n": self.max_contact_force_n,
            "slip_m": self.slip_m,
            "closing_time_s": self.closing_time_s,
            "finger_q_rad": {f"finger_{f}": list(q) for f, q in self.finger_q_rad.items()},
            "stability": {
                "stable": self.stable,
                "preshape_reached": self.preshape_ok,
                "fingers_settled": self.closed_settled,
                "max_joint_limit_violation_deg": self.max_joint_limit_violation_deg,
                "max_object_speed_m_s": self.max_object_speed_m_s,
            },
            "sim_time_s": self.sim_time_s,
            "notes": self.notes,
        }


# --- geometry of the trial ------------------------------------------------------------------------------


def _create_object(client: int, shape: str, size_m: Sequence[float], mass_kg: float,
                   position: np.ndarray, orientation_xyzw: Sequence[float]) -> int:
    if shape == "sphere":
        radius = size_m[0] / 2
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=client)
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=(0.8, 0.1, 0.1, 1), physicsClientId=client)
        inertia = [0.4 * mass_kg * radius**2] * 3
    elif shape == "cylinder":
        radius, length = size_m[0] / 2, size_m[1]
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=length, physicsClientId=client)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=length, rgbaColor=(0.2, 0.5, 0.2, 1),
                                  physicsClientId=client)
        side = mass_kg * (3 * radius**2 + length**2) / 12
        inertia = [side, side, 0.5 * mass_kg * radius**2]
    elif shape == "box":
        half = [s / 2 for s in size_m]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=(0.6, 0.4, 0.2, 1), physicsClientId=client)
        a, b, c = size_m
        inertia = [mass_kg * (b * b + c * c) / 12, mass_kg * (a * a + c * c) / 12, mass_kg * (a * a + b * b) / 12]
    else:  # ellipsoid: pybullet has no ellipsoid primitive; the convex hull of an icosphere scaled to it
        from workcell.world.meshes import ellipsoid_mesh

        semi = np.array(size_m) / 2
        vertices, normals, faces = ellipsoid_mesh(semi, 3)
        col = p.createCollisionShape(p.GEOM_MESH, vertices=vertices.tolist(), physicsClientId=client)
        vis = p.createVisualShape(p.GEOM_MESH, vertices=vertices.tolist(), indices=faces.reshape(-1).tolist(),
                                  normals=normals.tolist(), rgbaColor=(0.9, 0.5, 0.1, 1), physicsClientId=client)
        a, b, c = semi
        inertia = [mass_kg * (b * b + c * c) / 5, mass_kg * (a * a + c * c) / 5, mass_kg * (a * a + b * b) / 5]
    body = p.createMultiBody(baseMass=mass_kg, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                             basePosition=position.tolist(), baseOrientation=list(orientation_xyzw),
                             physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=OBJECT_LATERAL_FRICTION, localInertiaDiagonal=inertia,
                     spinningFriction=0.002, rollingFriction=0.0001, linearDamping=0.0, angularDamping=0.0,
                     physicsClientId=client)
    return body


def _object_orientation(world_from_palm: np.ndarray, shape: str) -> list[float]:
    """Cylinders lie along the palm y axis; boxes/ellipsoids have (x, y, z) = (approach, across, width)."""
    r = world_from_palm[:3, :3]
    if shape == "cylinder":  # pybullet cylinders run along their local z
        axes = np.column_stack([r[:, 0], r[:, 2], -r[:, 1]])
    elif shape in ("box", "ellipsoid"):
        axes = np.column_stack([r[:, 2], r[:, 0], r[:, 1]])
    else:
        axes = r
    return quaternion_from_matrix(axes).tolist()


# --- the trial ------------------------------------------------------------------------------------------


def run_grasp(client: int, request: GraspRequest, robot: Robot | None = None,
              sim: Simulation | None = None) -> GraspResult:
    """Run one trial on ``client`` (an empty world, or one with ``robot`` already loaded)."""
    request = request.validated()
    sim = sim if sim is not None else Simulation(client)
    robot = robot if robot is not None else Robot(client)
    hand = robot.hand
    notes: list[str] = []
    ready = robot.spec.keyframes["ready"]
    robot.set_arm_q(ready)
    robot.command_arm_q(ready)

    worst_violation = [0.0]
    fastest = [0.0]
    object_id = [-1]
    escaped = [False]

    def monitor(_: Simulation) -> None:
        worst_violation[0] = max(worst_violation[0], hand.joint_limit_violation_rad())
        if object_id[0] >= 0 and not escaped[0]:
            pos, _orn = p.getBasePositionAndOrientation(object_id[0], physicsClientId=client)
            if np.linalg.norm(np.asarray(pos) - robot.tcp_pose().position_m) > 0.15:
                escaped[0] = True  # it left the hand: falling afterwards is no launch
            else:
                speed = np.linalg.norm(p.getBaseVelocity(object_id[0], physicsClientId=client)[0])
                fastest[0] = max(fastest[0], float(speed))

    sim.add_hook(monitor)
    try:
        preshape_ok = hand.preshape(request.configuration, sim)
        if not preshape_ok:
            notes.append("the fingers did not reach their track position in time")
        world_from_palm = robot.world_from_link("palm")
        centre_palm = object_position_in_palm_m(request.configuration, request.shape, request.size_m)
        centre_world = world_from_palm[:3, :3] @ centre_palm + world_from_palm[:3, 3]
        orientation = _object_orientation(world_from_palm, request.shape)
        obj = _create_object(client, request.shape, request.size_m, request.mass_kg, centre_world, orientation)
        object_id[0] = obj
        p.performCollisionDetection(physicsClientId=client)
        if any(pt[8] < -0.001 for pt in p.getContactPoints(bodyA=robot.body_id, bodyB=obj, physicsClientId=client)):
            notes.append("the object does not fit in front of the open hand in this configuration")
        stem = p.createConstraint(obj, -1, -1, -1, p.JOINT_FIXED, (0, 0, 0), (0, 0, 0), centre_world.tolist(),
                                  childFrameOrientation=orientation, physicsClientId=client)
        p.changeConstraint(stem, maxForce=HOLD_CONSTRAINT_FORCE_N, physicsClientId=client)

        max_force = [0.0]

        def track_force(_: Simulation) -> None:
            per = hand.contacts(obj)
            max_force[0] = max(max_force[0], max(v for f in per.values() for v in f.values()))

        sim.add_hook(track_force)
        state = hand.close(request.force_n, sim)
        p.removeConstraint(stem, physicsClientId=client)

        world_from_tcp = robot.world_from_link("tcp")
        start_in_tcp = _in_frame(world_from_tcp, _position(client, obj))
        sim.run_for(request.settle_s)

        approach = robot.world_from_link("tcp")[:3, 2]
        ramp_s = 0.1
        pull_start = sim.sim_time_s

        def pull(s: Simulation) -> None:
            if request.pull_n <= 0:
                return
            scale = min(1.0, (s.sim_time_s - pull_start) / ramp_s)
            p.applyExternalForce(obj, -1, (approach * request.pull_n * scale).tolist(), _position(client, obj).tolist(),
                                 p.WORLD_FRAME, physicsClientId=client)

        # applyExternalForce lasts one step: apply before each step via a pre-step in the hook chain
        pull(sim)
        sim.add_hook(pull)
        sim.run_for(request.pull_s)
        sim.remove_hook(pull)
        sim.remove_hook(track_force)

        contacts = hand.contacts(obj)
        end_in_tcp = _in_frame(robot.world_from_link("tcp"), _position(client, obj))
        slip = float(np.linalg.norm(end_in_tcp - start_in_tcp))
        touching = sum(1 for f in FINGERS if any(v > CONTACT_THRESHOLD_N for v in contacts[f].values()))
        needed = len(CONFIGURATIONS[request.configuration].active_fingers)
        held = slip <= HELD_SLIP_LIMIT_M and touching >= min(2, needed) and not escaped[0]
        if CONFIGURATIONS[request.configuration].mode == PULL:
            held = slip <= HELD_SLIP_LIMIT_M and touching >= 1 and not escaped[0]
        return GraspResult(
            request=request, held=held, slip_m=slip, contacts=contacts, max_contact_force_n=max_force[0],
            palm_contact_n=hand.palm_contact_n(obj), preshape_ok=preshape_ok, closed_settled=state.settled,
            closing_time_s=state.closing_time_s,
            max_joint_limit_violation_deg=math.degrees(worst_violation[0]),
            max_object_speed_m_s=fastest[0], sim_time_s=sim.sim_time_s, finger_q_rad=state.finger_q_rad,
            notes=notes,
        )
    finally:
        sim.remove_hook(monitor)


def _position(client: int, body: int) -> np.ndarray:
    return np.asarray(p.getBasePositionAndOrientation(body, physicsClientId=client)[0])


def _in_frame(world_from_frame: np.ndarray, point_world: np.ndarray) -> np.ndarray:
    return world_from_frame[:3, :3].T @ (point_world - world_from_frame[:3, 3])


def grasp_trial(request: GraspRequest, image_path: str | None = None) -> GraspResult:
    """Run one trial in a fresh DIRECT client of its own (and disconnect it); optionally a picture."""
    request = request.validated()
    client = p.connect(p.DIRECT)
    try:
        sim = Simulation(client)
        robot = Robot(client)
        result = run_grasp(client, request, robot=robot, sim=sim)
        if image_path:
            from workcell.core.output import write_image

            write_image(image_path, render_hand(client, robot))
        return result
    finally:
        p.disconnect(physicsClientId=client)


def render_hand(client: int, robot: Robot, width: int = 640, height: int = 480) -> np.ndarray:
    """A picture of the hand from the side and slightly above (TinyRenderer, headless)."""
    tcp = robot.tcp_pose().position_m
    view = p.computeViewMatrix(cameraEyePosition=(tcp + np.array([-0.05, -0.35, 0.18])).tolist(),
                               cameraTargetPosition=tcp.tolist(), cameraUpVector=(0, 0, 1),
                               physicsClientId=client)
    projection = p.computeProjectionMatrixFOV(fov=45, aspect=width / height, nearVal=0.02, farVal=3.0,
                                              physicsClientId=client)
    _, _, rgba, _, _ = p.getCameraImage(width, height, view, projection, renderer=p.ER_TINY_RENDERER,
                                        physicsClientId=client)
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]


__all__ = ["GraspRequest", "GraspResult", "run_grasp", "grasp_trial"]
