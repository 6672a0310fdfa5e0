"""The underactuated three-finger hand: six grasp configurations, one tendon actuator per finger.

How the underactuation works (see docs/robot.md). Each finger's three joints are driven by one tendon
whose tension ``T`` is the finger's only actuator input. The tendon passes each joint on a pulley of
moment arm ``r_j`` and each joint has a preloaded return spring, so the joint torques are

    tau_j = r_j * T - preload_j - k_j * (q_j - q_open_j)

The motor winds the tendon at a set speed under a speed loop whose output, the tension, is capped by
``close(force_n)`` (a DC motor with a current limit). While the finger moves freely the loop needs
only the little tension that bends the proximal joint against its spring, which is below the middle
and distal preloads, so a free finger closes proximal first; when the proximal phalanx is stopped by
the object the tendon stalls, the tension rises, and the middle and distal joints close until they
touch too (self-adaptive enveloping). With everything stopped the tension reaches the cap: the grip.

In a pinch configuration the tendon is routed past the middle and distal pulleys (r = 0, like Robotiq's
pinch mode): the middle joint stays locked straight and a parallel linkage (a pybullet JOINT_GEAR
constraint, ``q3 = -q1``) bends the distal joint back as the proximal closes, so the distal pads stay
parallel to the approach axis and face each other. Without it, straight fingers reaching a 10 mm object
lean in ~21 deg, and the squeeze pushes the object down the tilted pads toward the palm. The distal's
URDF range therefore reaches below straight (-31.5 deg); outside pinch the hand keeps a straight stop at
0 on the middle and distal joints (the "free" lower limit), as on a finger without the linkage.

Nothing here is kinematic: every joint torque is applied through pybullet's joint motors, the motor of
each joint being a velocity motor whose force cap is ``|tau_j|`` and whose target speed is the finger's
speed limit in the direction of ``tau_j``. Solved inside the constraint solver, this is a torque source
that cannot make the 20-g phalanges unstable at 240 Hz (an explicit torque would need a tiny step).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping

import numpy as np
import pybullet as p

from planning.kinematic_tree import KinematicTree
from urdf.model import POSITION_1_SPREAD_RAD
from workcell.core.sim import Simulation
from workcell.robot.configurations import (
    CONFIGURATIONS,
    ENVELOP,
    FINGER_POSITIONS_DEG,
    FINGERS,
    PHALANGES,
    PINCH,
    PULL,
    GraspState,
    TendonModel,
    spec_of,
)

log = logging.getLogger(__name__)

MAX_GRIP_FORCE_LIMIT_N = 60.0  # the tendons and joints are rated for this (Robotiq 3F: 15-60 N)
DEFAULT_GRIP_FORCE_N = 15.0

# Contact parameters of the rubber pads and the palm (documented in docs/robot.md).
PAD_LATERAL_FRICTION = 1.0
PAD_SPINNING_FRICTION = 0.005
PAD_ROLLING_FRICTION = 0.001
PALM_LATERAL_FRICTION = 0.8
# The pads are a few millimetres of rubber, not rigid: contact stiffness of a ~3 mm silicone layer
# (E ~ 1 MPa) under a fruit-sized sphere at a few newtons, k = E A / t ~ 2e4 N/m (0.25 mm at 5 N), with
# damping near 0.6 of critical for a phalanx's reflected mass (~0.06 kg). A rigid three-finger cage with
# nine contacts is statically indeterminate: which phalanx carries the load was decided by the order the
# solver visited the contacts (adding links elsewhere on the robot changed the grasps). With compliant
# pads each contact's force follows its own deflection, so the share is set by the geometry.
PAD_CONTACT_STIFFNESS_N_M = 2.0e4
PAD_CONTACT_DAMPING_N_S_M = 40.0
STOP_APPROACH_GAIN_1_S = 60.0  # speed target = gain * distance to the stop, capped by the speed limit
STOP_BAND_RAD = math.radians(0.5)
JOINT_ARMATURE_KG_M2 = 1e-4
# A held joint may give this much before its lock bears: a worm drive's backlash (a few arcmin). It must
# stay below what unloads a pad: under a pull the distal pads carry the object and their reaction opens
# the proximal joint against the tendon; 0.3 deg of give let the proximal pad (0.25 mm deflected at 5 N)
# lift off the sphere, 0.1 deg (0.07 mm at the pad) keeps it pressed.
HOLD_BACKLASH_RAD = math.radians(0.1)
RATCHET_STEP_RAD = math.radians(0.1)
PINCH_STOP_RAD = math.radians(1.5)  # the middle's pinch stop sits this far inside its straight limit
STRAIGHT_RAD = 0.0  # the middle and distal joints' straight stop outside the pinch linkage
LINKAGE_ERP = 0.8  # the pinch linkage's position-error correction per step (it drifts without one)


class _FingerDrive:
    """The state of one finger's actuator between physics steps."""

    __slots__ = ("arms", "tension_n", "tension_cap_n", "closing", "held_q_rad", "linkage")

    def __init__(self) -> None:
        self.arms = (0.0, 0.0, 0.0)
        self.tension_n = 0.0
        self.tension_cap_n = 0.0
        self.closing = False
        self.held_q_rad: list[float | None] = [None, None, None]
        """Per joint: the angle it may not open beyond (the self-locking drive), or None while free."""
        self.linkage: int | None = None
        """The pinch linkage's gear constraint (proximal -> distal) while it is engaged, else None."""

    def release(self) -> None:
        self.closing = False
        self.tension_n = 0.0
        self.held_q_rad = [None, None, None]
        self.linkage = None


class Hand:
    """Preshape, close and open the three-finger hand of one robot body."""

    def __init__(
        self,
        client: int,
        body_id: int,
        joint_index_by_name: Mapping[str, int],
        tree: KinematicTree,
        sim: Simulation | None = None,
        tendon: TendonModel | None = None,
    ) -> None:
        self.client = client
        self.body_id = body_id
        self.tendon = tendon if tendon is not None else TendonModel()
        self._spread = {f: joint_index_by_name[f"finger_{f}_spread_joint"] for f in (1, 2)}
        self._joints = {f: tuple(joint_index_by_name[f"finger_{f}_joint_{k}"] for k in (1, 2, 3)) for f in FINGERS}
        self.finger_joint_indices: tuple[int, ...] = tuple(j for f in FINGERS for j in self._joints[f])
        infos = {j: p.getJointInfo(body_id, j, physicsClientId=client) for j in
                 (*self.finger_joint_indices, *self._spread.values())}
        self.lower_rad = {j: infos[j][8] for j in infos}
        """The URDF's lower limits (the distal's reaches below straight for the pinch linkage)."""
        self.upper_rad = {j: infos[j][9] for j in infos}
        self._free_lower_rad = {j: self.lower_rad[j] for j in infos}
        """The lower stops outside the pinch linkage: straight for the middle and distal joints."""
        for f in FINGERS:
            for j in self._joints[f][1:]:
                self._free_lower_rad[j] = max(self.lower_rad[j], STRAIGHT_RAD)
        self._stop_torque_nm = {j: infos[j][10] for j in infos}  # the joint's rated torque (URDF effort)
        # the spread joints' zero is finger position 1 (+-22 deg), as the generator wrote it
        self._spread_zero_rad = {1: POSITION_1_SPREAD_RAD, 2: -POSITION_1_SPREAD_RAD}
        self.palm_link = joint_index_by_name["palm_joint"]  # a link's index is its parent joint's
        self.link_indices: frozenset[int] = tree.subtree(self.palm_link)
        """The palm and every link beyond it: what a force sensor between wrist and palm carries."""
        self._phalanx_of_link = {j: (f, PHALANGES[k]) for f in FINGERS for k, j in enumerate(self._joints[f])}
        self._drives = {f: _FingerDrive() for f in FINGERS}
        self._max_grip_force_n = DEFAULT_GRIP_FORCE_N * 2
        self.configuration: int | None = None
        self._sim: Simulation | None = None
        self._set_contact_parameters()
        for j in self.finger_joint_indices:  # switch pybullet's default joint motors off
            p.setJointMotorControl2(body_id, j, p.VELOCITY_CONTROL, force=0.0, physicsClientId=client)
            # the mechanical stops: pybullet's joint-limit constraint, as strong as the joint is rated
            p.changeDynamics(body_id, j, jointLowerLimit=self._free_lower_rad[j], jointUpperLimit=self.upper_rad[j],
                             jointLimitForce=self._stop_torque_nm[j], physicsClientId=client)
            # reflected drive inertia ("armature", as MuJoCo calls it): the tendon, pulleys and the motor
            # rotor seen at the joint; without it the 15-40 g phalanges ring in the solver at 240 Hz
            inertia = p.getDynamicsInfo(body_id, j, physicsClientId=client)[2]
            p.changeDynamics(body_id, j, localInertiaDiagonal=[i + JOINT_ARMATURE_KG_M2 for i in inertia],
                             physicsClientId=client)
        self._command_open()
        if sim is not None:
            self._attach(sim)

    # --- set-up -------------------------------------------------------------------------------------------

    def _set_contact_parameters(self) -> None:
        for j in self.finger_joint_indices:
            p.changeDynamics(self.body_id, j, lateralFriction=PAD_LATERAL_FRICTION,
                             spinningFriction=PAD_SPINNING_FRICTION, rollingFriction=PAD_ROLLING_FRICTION,
                             physicsClientId=self.client)
            p.changeDynamics(self.body_id, j, contactStiffness=PAD_CONTACT_STIFFNESS_N_M,
                             contactDamping=PAD_CONTACT_DAMPING_N_S_M, physicsClientId=self.client)
        p.changeDynamics(self.body_id, self.palm_link, lateralFriction=PALM_LATERAL_FRICTION,
                         physicsClientId=self.client)

    def _attach(self, sim: Simulation) -> None:
        if sim.client != self.client:
            raise ValueError("the simulation runs on another pybullet client than the hand")
        if self._sim is sim:
            return
        if self._sim is not None:
            self._sim.remove_hook(self._actuate)
        self._sim = sim
        sim.add_hook(self._actuate)

    # --- grip force ---------------------------------------------------------------------------------------

    @property
    def max_grip_force_n(self) -> float:
        """The largest grip force ``close`` accepts (settable within (0, 60] N)."""
        return self._max_grip_force_n

    @max_grip_force_n.setter
    def max_grip_force_n(self, value: float) -> None:
        value = float(value)
        if not (math.isfinite(value) and 0.0 < value <= MAX_GRIP_FORCE_LIMIT_N):
            raise ValueError(f"max_grip_force_n must be in (0, {MAX_GRIP_FORCE_LIMIT_N}] N, got {value}")
        self._max_grip_force_n = value

    # --- commands -----------------------------------------------------------------------------------------

    def spread_targets_rad(self, configuration: int) -> dict[int, float]:
        """Spread-joint targets for a configuration's finger position."""
        spec = spec_of(configuration)
        angles = FINGER_POSITIONS_DEG[spec.finger_position]
        return {f: math.radians(angles[f - 1]) - self._spread_zero_rad[f] for f in (1, 2)}

    def preshape_q(self, configuration: int) -> dict[int, float]:
        """Joint positions (joint index -> rad) of the open hand preshaped for ``configuration``."""
        q = self._open_fingers_q(spec_of(configuration).number)
        q.update({self._spread[f]: t for f, t in self.spread_targets_rad(configuration).items()})
        return q

    def preshape(self, configuration: int, sim: Simulation, timeout_s: float = 2.0) -> bool:
        """Open the fingers and move fingers 1 and 2 along the track; True once both are in place."""
        spec = spec_of(configuration)
        self._attach(sim)
        self.configuration = spec.number
        self._release()
        self._command_open()
        targets = self.spread_targets_rad(configuration)
        for f, target in targets.items():
            p.setJointMotorControl2(self.body_id, self._spread[f], p.POSITION_CONTROL, targetPosition=target,
                                    force=3.0, maxVelocity=2.0, physicsClientId=self.client)

        def in_place() -> bool:
            return all(abs(self._q(self._spread[f]) - t) < math.radians(0.5) for f, t in targets.items()) and \
                self._fingers_open()

        return sim.run_for(timeout_s, until=in_place)

    def close(self, force_n: float, sim: Simulation, timeout_s: float = 1.0) -> GraspState:
        """Wind the active fingers' tendons up to grip ``force_n``, wait until the fingers rest, then hold.

        Settled means: every active finger's tendon is at its cap and wound slower than
        ``settle_tendon_speed_m_s`` (the motor has stalled on the object) for ``settle_steps`` steps.
        From then on (and after a timeout too) each joint is held where it stopped against opening, as
        the self-locking worm drives of the BH8 and the Robotiq 3F hold a grasp without power; the
        tendon keeps squeezing with the capped tension.
        """
        force_n = float(force_n)
        if not (math.isfinite(force_n) and 0.0 < force_n <= self._max_grip_force_n):
            raise ValueError(f"grip force must be in (0, {self._max_grip_force_n}] N, got {force_n}")
        if self.configuration is None:
            raise RuntimeError("preshape a configuration before closing the hand")
        self._attach(sim)
        spec = CONFIGURATIONS[self.configuration]
        model = self.tendon
        arms = _routing(spec.mode, model.moment_arm_m)
        tension_cap = force_n * model.reference_lever_m / model.moment_arm_m[0]
        self._release()
        for f, drive in self._drives.items():
            drive.closing = f in spec.active_fingers
            drive.arms = arms
            drive.tension_cap_n = tension_cap if drive.closing else 0.0
            if drive.closing and spec.mode == PINCH:
                middle = self._joints[f][1]  # locked straight, a hair inside the limit against the tip load
                self._hold(drive, 1, middle, self._free_lower_rad[middle] + PINCH_STOP_RAD)
                self._engage_linkage(f, drive)
            if drive.closing and spec.mode == PULL:  # the hook: the proximal stays where the preshape put it
                self._hold(drive, 0, self._joints[f][0], self._q(self._joints[f][0]) - HOLD_BACKLASH_RAD)
        active = [j for f in spec.active_fingers for j in self._joints[f]]
        start = sim.sim_time_s
        quiet_steps = [0]

        def settled() -> bool:
            speeds = np.array([s[1] for s in p.getJointStates(self.body_id, active, physicsClientId=self.client)])
            tendon_speeds = speeds.reshape(-1, 3) @ np.asarray(arms)
            slow = float(np.max(np.abs(tendon_speeds))) < model.settle_tendon_speed_m_s
            stalled = all(d.tension_n >= 0.98 * d.tension_cap_n for d in self._drives.values() if d.closing)
            quiet_steps[0] = quiet_steps[0] + 1 if slow and stalled else 0
            return quiet_steps[0] >= model.settle_steps

        done = sim.run_for(timeout_s, until=settled)
        for f in spec.active_fingers:
            drive = self._drives[f]
            for k, j in enumerate(self._joints[f]):
                if drive.held_q_rad[k] is None and not (k == 2 and drive.linkage is not None):
                    self._hold(drive, k, j, self._q(j) - HOLD_BACKLASH_RAD)
        return GraspState(
            configuration=spec.number,
            settled=done,
            closing_time_s=sim.sim_time_s - start,
            tension_n=max(d.tension_n for d in self._drives.values()),
            finger_q_rad=self.finger_q(),
        )

    def open(self, sim: Simulation, timeout_s: float = 1.0) -> bool:
        """Release the tendons and drive the fingers back to their open pose."""
        self._attach(sim)
        self._release()
        self._command_open()
        return sim.run_for(timeout_s, until=self._fingers_open)

    # --- state --------------------------------------------------------------------------------------------

    @property
    def contact_link_indices(self) -> frozenset[int]:
        """The links that touch what the hand holds: the palm and every phalanx."""
        return frozenset((self.palm_link, *self._phalanx_of_link))

    def finger_q(self) -> dict[int, tuple[float, float, float]]:
        states = p.getJointStates(self.body_id, self.finger_joint_indices, physicsClientId=self.client)
        q = [s[0] for s in states]
        return {f: tuple(q[3 * i: 3 * i + 3]) for i, f in enumerate(FINGERS)}

    def contacts(self, object_body_id: int) -> dict[int, dict[str, float]]:
        """Normal force (N) on ``object_body_id`` per finger and phalanx, penetrating points only."""
        out = {f: dict.fromkeys(PHALANGES, 0.0) for f in FINGERS}
        for point in p.getContactPoints(bodyA=self.body_id, bodyB=object_body_id, physicsClientId=self.client):
            if point[8] >= 0.0:
                continue  # a near point, not a contact
            where = self._phalanx_of_link.get(point[3])
            if where is not None:
                out[where[0]][where[1]] += point[9]
        return out

    def contacts_any(self) -> dict[int, dict[str, float]]:
        """Tactile sensing: normal force (N) per finger and phalanx from anything outside the robot."""
        out = {f: dict.fromkeys(PHALANGES, 0.0) for f in FINGERS}
        for point in p.getContactPoints(bodyA=self.body_id, physicsClientId=self.client):
            if point[8] >= 0.0 or point[2] == self.body_id:
                continue
            where = self._phalanx_of_link.get(point[3])
            if where is not None:
                out[where[0]][where[1]] += point[9]
        return out

    def pressed_point_m(self) -> np.ndarray | None:
        """Tactile: where on the hand (world frame) the pad that feels the largest force from outside the
        robot is pressed now (the force-weighted point of its contacts), None when none feels any."""
        force: dict[int, float] = {}
        moment: dict[int, np.ndarray] = {}
        for pt in p.getContactPoints(bodyA=self.body_id, physicsClientId=self.client):
            if pt[8] < 0.0 and pt[2] != self.body_id and pt[3] in self.link_indices:
                force[pt[3]] = force.get(pt[3], 0.0) + pt[9]
                moment[pt[3]] = moment.get(pt[3], np.zeros(3)) + pt[9] * np.asarray(pt[5], dtype=float)
        if not force:
            return None
        link = max(force, key=force.get)
        return moment[link] / max(force[link], 1e-12)

    def external_force_n(self) -> np.ndarray:
        """The force (N, world frame) that everything outside the robot exerts on the hand through contact.

        This is what a force sensor between the wrist and the palm reads beyond the hand's own weight when
        the hand is at rest: a held fruit's weight, wood or a neighbour the hand leans on. The sum runs over
        every penetrating contact on :attr:`link_indices`.

        pybullet reports a contact's friction directions for the pair in its own order (body A first, as
        the unfiltered ``getContactPoints`` lists it) and does not turn them when a query swaps A and B, as
        it does the normal; so the sum reads the unfiltered list, where the force on A is the normal force
        along the normal on B plus the two friction forces along their directions. (Checked on a held
        sphere's momentum balance, with the robot first and second. pybullet's joint force-torque sensor
        on the palm joint read held apples at 0.58-1.63 times their mass, 5th-95th percentile over 34
        picks; bullet3 issues #4451 and #4583 describe wrong multibody joint reactions.)
        """
        total = np.zeros(3)
        for pt in p.getContactPoints(physicsClientId=self.client):
            if pt[8] >= 0.0 or (pt[1] == self.body_id) == (pt[2] == self.body_id):
                continue  # a near point, the robot against itself, or a contact elsewhere in the world
            on_a = pt[9] * np.asarray(pt[7]) + pt[10] * np.asarray(pt[11]) + pt[12] * np.asarray(pt[13])
            if pt[1] == self.body_id and pt[3] in self.link_indices:
                total += on_a
            elif pt[2] == self.body_id and pt[4] in self.link_indices:
                total -= on_a
        return total

    def palm_contact_n(self, object_body_id: int | None = None) -> float:
        """The palm pad's normal force (N): from ``object_body_id`` (a lab's known object), or, as the pad
        feels it, from anything outside the robot (None)."""
        if object_body_id is None:
            points = p.getContactPoints(bodyA=self.body_id, linkIndexA=self.palm_link, physicsClientId=self.client)
        else:
            points = p.getContactPoints(bodyA=self.body_id, bodyB=object_body_id, linkIndexA=self.palm_link,
                                        physicsClientId=self.client)
        return sum(pt[9] for pt in points if pt[8] < 0.0 and pt[2] != self.body_id)

    def joint_limit_violation_rad(self) -> float:
        """How far the worst finger or spread joint is beyond its limit (0 when all are inside): the
        URDF's limits, and the straight stops of the middle and distal joints outside the pinch linkage."""
        linked = {self._joints[f][2] for f, drive in self._drives.items() if drive.linkage is not None}
        worst = 0.0
        for j in self.lower_rad:
            q = self._q(j)
            lower = self.lower_rad[j] if j in linked else self._free_lower_rad[j]
            worst = max(worst, lower - q, q - self.upper_rad[j])
        return worst

    # --- the actuator, every physics step -----------------------------------------------------------------

    def _q(self, joint: int) -> float:
        return p.getJointState(self.body_id, joint, physicsClientId=self.client)[0]

    def _open_pose(self) -> dict[int, float]:
        return self._open_fingers_q(self.configuration)

    def _open_fingers_q(self, configuration: int | None) -> dict[int, float]:
        """Proximal splayed out for envelop (room for a 100 mm fruit), straight for pinch and pull (the
        pull's hook is the straight proximal with the middle and distal curled over the bar)."""
        spec = CONFIGURATIONS.get(configuration) if configuration else None
        splay = -0.30 if spec is None or spec.mode == ENVELOP else 0.0
        return {j: (splay if k == 0 else 0.0) for f in FINGERS for k, j in enumerate(self._joints[f])}

    def _fingers_open(self) -> bool:
        return all(abs(self._q(j) - q) < math.radians(2.0) for j, q in self._open_pose().items()
                   if not self._drives[self._finger_of(j)].closing)

    def _finger_of(self, joint: int) -> int:
        return self._phalanx_of_link[joint][0]

    def _command_open(self) -> None:
        pose = self._open_pose()
        for j, q in pose.items():
            p.setJointMotorControl2(self.body_id, j, p.POSITION_CONTROL, targetPosition=q, force=1.0,
                                    maxVelocity=self.tendon.joint_speed_limit_rad_s / 2, physicsClientId=self.client)

    def _hold(self, drive: _FingerDrive, k: int, joint: int, angle_rad: float) -> float:
        """Lock joint ``k`` against opening below ``angle_rad``: its lower limit moves there."""
        held = float(np.clip(angle_rad, self._free_lower_rad[joint], self.upper_rad[joint] - STOP_BAND_RAD))
        drive.held_q_rad[k] = held
        self._set_lower_limit(joint, held)
        return held

    def _ratchet(self, drive: _FingerDrive, k: int, joint: int, q: float) -> float:
        """Advance joint ``k``'s held angle as the finger closes further (never back)."""
        held = drive.held_q_rad[k]
        if q - HOLD_BACKLASH_RAD > held + RATCHET_STEP_RAD:
            held = self._hold(drive, k, joint, q - HOLD_BACKLASH_RAD)
        return held

    def _set_lower_limit(self, joint: int, lower_rad: float) -> None:
        p.changeDynamics(self.body_id, joint, jointLowerLimit=lower_rad, jointUpperLimit=self.upper_rad[joint],
                         jointLimitForce=self._stop_torque_nm[joint], physicsClientId=self.client)

    def _engage_linkage(self, finger: int, drive: _FingerDrive) -> None:
        """Couple the distal joint to the proximal, ``q3 = -q1``: the distal pad stays parallel to the
        approach axis while the proximal closes (the middle being locked straight). The distal gets its
        full URDF range for it; the linkage is as strong as the distal joint is rated."""
        proximal, _, distal = self._joints[finger]
        self._set_lower_limit(distal, self.lower_rad[distal])
        gear = p.createConstraint(self.body_id, proximal, self.body_id, distal, p.JOINT_GEAR, (0.0, 1.0, 0.0),
                                  (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), physicsClientId=self.client)
        p.changeConstraint(gear, gearRatio=1.0, erp=LINKAGE_ERP, maxForce=self._stop_torque_nm[distal],
                           physicsClientId=self.client)
        drive.linkage = gear

    def _release(self) -> None:
        """Tendons slack, every self-locking hold and pinch linkage let go (the free lower stops back)."""
        for f, drive in self._drives.items():
            for k, held in enumerate(drive.held_q_rad):
                if held is not None:
                    self._set_lower_limit(self._joints[f][k], self._free_lower_rad[self._joints[f][k]])
            if drive.linkage is not None:
                p.removeConstraint(drive.linkage, physicsClientId=self.client)
                distal = self._joints[f][2]
                self._set_lower_limit(distal, self._free_lower_rad[distal])
            drive.release()

    def _actuate(self, sim: Simulation) -> None:
        """Apply the tendon torques of the closing fingers (a Simulation hook, after every step)."""
        model = self.tendon
        dt = sim.time_step_s
        for f, drive in self._drives.items():
            if not drive.closing:
                continue
            joints = self._joints[f]
            states = p.getJointStates(self.body_id, joints, physicsClientId=self.client)
            tendon_speed = sum(arm * state[1] for arm, state in zip(drive.arms, states, strict=True))
            drive.tension_n += model.tension_gain_n_per_m * (model.winding_speed_m_s - tendon_speed) * dt
            drive.tension_n = min(drive.tension_cap_n, max(0.0, drive.tension_n))
            velocities, forces = [], []
            for k, (j, state) in enumerate(zip(joints, states, strict=True)):
                q = state[0]
                if k == 2 and drive.linkage is not None:  # the linkage drives the distal, not its spring
                    velocities.append(0.0)
                    forces.append(0.0)
                    continue
                tau = (drive.arms[k] * drive.tension_n - model.preload_nm[k]
                       - model.spring_nm_per_rad[k] * (q - self._free_lower_rad[j]))
                held = drive.held_q_rad[k]
                if held is not None:
                    held = self._ratchet(drive, k, j, q)
                # Toward a stop the speed target falls to zero at the stop (pybullet's joint-limit
                # constraint, rated-torque strong, does the holding). A held joint's lower stop is its
                # held angle: the self-locking drive is a lower limit that ratchets closed with the finger.
                lower = self._free_lower_rad[j] if held is None else held
                if tau > 0:
                    stop, gap = self.upper_rad[j], self.upper_rad[j] - q
                else:
                    stop, gap = lower, q - lower
                speed = float(np.clip((stop - q) * STOP_APPROACH_GAIN_1_S, -model.joint_speed_limit_rad_s,
                                      model.joint_speed_limit_rad_s))
                # past the stop the holding torque grows with the overshoot, up to the rated torque: a
                # stiff but smooth stop beside pybullet's limit constraint
                overshoot = max(0.0, -gap)
                velocities.append(speed)
                forces.append(abs(tau) + self._stop_torque_nm[j] * min(1.0, overshoot / STOP_BAND_RAD))
            p.setJointMotorControlArray(self.body_id, joints, p.VELOCITY_CONTROL, targetVelocities=velocities,
                                        forces=forces, physicsClientId=self.client)


def _routing(mode: str, moment_arm_m: tuple[float, float, float]) -> tuple[float, float, float]:
    """The tendon's moment arms in a mode: pinch bypasses the middle and distal pulleys (they stay on
    their straight stops, the tips meet as rigid levers); pull bypasses the proximal (held where the
    preshape left it) so the middle and distal curl into a hook; envelop uses all three."""
    if mode == PINCH:
        return (moment_arm_m[0], 0.0, 0.0)
    if mode == PULL:
        return (0.0, moment_arm_m[1], moment_arm_m[2])
    return moment_arm_m
