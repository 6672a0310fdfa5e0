"""The robot's world model from its own sensing: the occupancy map of every depth frame it took, the
fruit it perceived as balls, and the planning world built from the two.

This is ``episode.world_model = "sensed"`` (the honest mode); :mod:`workcell.skills.privileged` is the
labelled upper bound that hands the robot the simulator's truth. Both answer the same questions for the
skills (:class:`SensedWorld` has the methods of :class:`~workcell.skills.privileged.PrivilegedAccess`),
so the skills do not know which one they act on.

What goes in: frames (pixels, depth and the camera's pose from the joint encoders), the percepts
perception made of them, the robot's own joint encoders (to cut its own body out of the frames, as
MoveIt's self filter does, by drawing the robot's model from the same camera), and what the robot
knows by design: the ground is flat at z = 0, where its ground bins stand, the working section it
faces, and its species' harvest method. Nothing here reads the scene.

What the planner avoids (:meth:`SensedWorld.blocked`):

- voxels occupied by anything but foliage (foliage the hand pushes through when the scenario's leaves
  do not collide), grown by one voxel: a ray passing a thin spur's voxel clears it, and the grown map
  holds every wood point the survey saw (docs/episodes.md gives the figures);
- unknown voxels inside the canopy box (the working section grown by ``CANOPY_MARGIN_M``) by
  ``unknown``: "hand-only" (the default): the hand may go where no camera saw within ``HAND_UNSEEN_M`` of
  the fruit it reaches for and of where it set out from (its moves are guarded, and its close looks clear
  the space in front of it), the arm behind the wrist may not (``ARM_LINKS``: the links that met hidden
  wood hardest, where the wrist's force sensor cannot feel it); "free", as
  MoveIt's OctoMap planning scene treats them (the arm may meet hidden wood); "occupied" for every link,
  which leaves most fruit behind leaves unreachable (docs/episodes.md gives all three);
- every perceived fruit as a ball of its largest semi-axis (the voxels of its surface carved out), so
  that the target and the neighbours the fingers may brush aside can be told from the wood.

Round the fruit the robot looks at closely (:meth:`SensedWorld.focus`) the planner's obstacles come
from a finer map (``FINE_VOXEL_M``, ``FINE_HALF_M`` each side) of the same evidence: every frame's rays and
every mark the robot made since the episode began, replayed into it, and the frames after. Its wood is
grown by one of its own voxels: the fingers wrap the fruit beside its spur, where the coarse map's growth
walled the straight approach in.

Identities are the robot's own: fruit ids are indices of :attr:`SensedWorld.fruit` (tracks of
percepts that coincide, :func:`perception.pipeline.same_fruit`), never simulated body ids.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as p
from scipy import ndimage

from perception.camera import CameraModel
from perception.capture import capture, tiny_renderer
from perception.colour import MIN_BRIGHTNESS, chromaticity, colour_distance, species_labels
from perception.detect import DetectorSettings
from perception.free_space import FreeSpaceSettings
from perception.occupancy import FOLIAGE, FRUIT, OTHER, OccupancyMap, OccupancySettings, boxes, rays_of
from perception.pipeline import Percept, same_fruit, sees_past
from perception.types import Frame, Measurement, SpeciesPrior
from planning.checker_model import GROUP_KEEP_OUT, GROUP_LEAVES_KEEP_OUT, KEEP_OUT_MASKS
from planning.pybullet_checker import base_link_frame, load_twin
from workcell.robot.body_points import link_interior_points
from workcell.skills.sensing import Survey
from workcell.world.orchard import MAX_COMPOUND_CHILDREN, spatial_groups
from workcell.world.planning_world import (
    BULLET_CONTACT_BREAKING_THRESHOLD_M,
    DEFAULT_CLEARANCE_M,
    DEFAULT_DISTANCE_RANGE_M,
    PlanningWorld,
)

log = logging.getLogger(__name__)

CANOPY_MARGIN_M = 0.10
"""The canopy box, where unknown space counts as occupied: the working section grown by this much."""
GRID_MARGIN_M = (0.8, 0.6, 0.4)
"""The map covers the working section grown by this much (the aisle in front of it, both sides, above)."""
FRUIT_CARVE_MARGIN_M = 0.015
"""A perceived fruit's ball carves its surface voxels out of the obstacles up to this beyond its radius."""
UNGROWN_NEAR_FRUIT_M = 0.04
"""Within this of a perceived fruit's surface the wood voxels are not grown: the fingers wrap the fruit
there, beside the spur it hangs on, which the grown map would wall in."""
SELF_FILTER_MARGIN_M = 0.03
"""A return within this of the robot's own drawn depth is the robot, not the world."""
SELF_FILTER_SIZE_PX = (320, 240)
"""The robot's model is drawn at this size for the self filter, its outline grown by
``SELF_FILTER_GROW_PX`` (pixels of the frame) so that the edges of the fingers are the robot too."""
SELF_FILTER_GROW_PX = 4
CONTACT_MARK_M = 0.03
"""An unexpected contact marks the map occupied within this of where it was felt."""
MARK_OFF_PLATFORM_M = 0.05
"""A contact mark leaves out voxels this close to the robot's platform (mast, carriage, rack bins): what
the hand meets there is the robot's own or a fruit it put in a bin, and a mark on the carriage put every
later plan's start in collision."""
MAP_OBSTACLE = -10
"""The id the planning world's map boxes go by (fruit go by their track index, 0 and up)."""
GROUND = -11
GROUND_BIN = -12
UNSEEN = -13
"""The id of the keep-out boxes of unknown canopy space (``unknown = "hand-only"``)."""
UNKNOWN_POLICIES = ("hand-only", "free", "occupied")
ARM_LINKS = frozenset({"shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link"})
"""The arm behind the wrist: kept out of unknown canopy space by the "hand-only" policy."""
LEAVES_KEEP_OUT_LINKS = frozenset({"shoulder_link", "upper_arm_link", "forearm_link"})
"""The arm's long links: also kept out of voxels whose hits are leaves by "hand-only" (a leaf cluster hides
the wood it grows on; the wrists, near the hand, may pass them)."""
BODY_LINKS = ARM_LINKS | {"wrist_3_link", "palm"}
"""Links whose place marks unknown space free as the robot moves (:meth:`SensedWorld.body_moved`): the
fingers are too thin for a point a voxel inside them."""
BODY_INSET_M = 0.01
"""Only points this far inside the links' collision geometry count: the voxel holding one cannot reach
much beyond the link's surface."""
BODY_MOVED_RAD = 0.02
"""The body's place is taken again once a joint moved this much since the last time."""
UNSEEN_CELL_VOXELS = 4
"""Unknown space is boxed for the arm in cells of this many voxels a side (8 cm), a cell counting when
most of its voxels are unknown: 4 cm cells made five times the boxes and doubled a reach query's time."""
LEAF_CELL_VOXELS = 2
"""Leaves are boxed for the arm's long links in cells of this many voxels a side (4 cm), a cell counting when
any of its voxels is a leaf's: voxel by voxel made six times the map's own boxes and doubled planning time."""
HAND_UNSEEN_M = 0.25
"""Under "hand-only" the hand may enter unknown cells this close to the focused fruit or to the hand's place
when the focus was set (the pre-grasp pose, the approach and the way out); farther ones it avoids too."""
FINE_VOXEL_M = 0.01
"""The fine map's voxel: half the coarse map's, so that each coarse voxel holds 2 x 2 x 2 fine ones."""
FINE_HALF_M = 0.20
"""The fine map covers the focused fruit's centre this far each side (the hand's approach and its pull)."""
FINE_SAME_FOCUS_M = 0.05
"""A focus this close to the fine map's keeps the map (a look again at the same fruit)."""
CLIPPER_REACH_M = 0.06
"""The clipper cuts the stem of the fruit whose centre is this close to the point between the fingers."""


def cell_blocks(mask: np.ndarray, k: int) -> np.ndarray:
    """``mask`` (trimmed to whole cells) as (nx, k, ny, k, nz, k): reduce over axes (1, 3, 5) for cells of k
    voxels a side."""
    n = np.array(mask.shape) // k
    return mask[:n[0] * k, :n[1] * k, :n[2] * k].reshape(n[0], k, n[1], k, n[2], k)


@dataclass
class FruitTrack:
    """One fruit as the robot knows it: its latest measurement, where it was last seen."""

    measurement: Measurement
    gone: bool = False

    @property
    def centre_m(self) -> np.ndarray:
        return np.asarray(self.measurement.centre_world_m, dtype=float)

    @property
    def radius_m(self) -> float:
        return 0.5 * float(max(self.measurement.dims_m))


class SelfFilter:
    """The robot's model alone on a client of its own, posed from the encoders and drawn from a camera's
    pose: which pixels of a frame show the robot itself."""

    def __init__(self, robot) -> None:
        self.robot = robot
        self.client = p.connect(p.DIRECT)
        pos, orn = base_link_frame(robot.client, robot.body_id)
        self.body = load_twin(self.client, robot.spec.urdf_path, pos, orn, merge_fixed_links=False)
        self.joints = list(range(p.getNumJoints(robot.body_id, physicsClientId=robot.client)))
        self.renderer = tiny_renderer(self.client)
        tree = robot.tree  # the model is the same URDF, links unmerged: the same link indices
        self.platform_links = [link for link in tree.links
                               if all(tree.joint_types[j] != p.JOINT_REVOLUTE for j in tree.path_to_base(link))]
        """The links no revolute joint moves: the base, the mast, the carriage and the rack bins on it."""

    def pose_from_encoders(self) -> None:
        """The model's joints set to the robot's joint encoders."""
        states = p.getJointStates(self.robot.body_id, self.joints, physicsClientId=self.robot.client)
        for j, state in zip(self.joints, states, strict=True):
            p.resetJointState(self.body, j, state[0], physicsClientId=self.client)

    def platform_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) world AABBs, each (N, 3), of :attr:`platform_links` at the encoders' posture."""
        self.pose_from_encoders()
        aabbs = [p.getAABB(self.body, j, physicsClientId=self.client) for j in self.platform_links]
        return np.array([a[0] for a in aabbs], dtype=float), np.array([a[1] for a in aabbs], dtype=float)

    def world_from_links(self, links: list[int]) -> list[np.ndarray]:
        """4x4 world poses of the URDF frames of ``links`` at the encoders' posture."""
        self.pose_from_encoders()
        out = []
        for state in p.getLinkStates(self.body, links, computeForwardKinematics=True, physicsClientId=self.client):
            m = np.eye(4)
            m[:3, :3] = np.asarray(p.getMatrixFromQuaternion(state[5]), dtype=float).reshape(3, 3)
            m[:3, 3] = state[4]
            out.append(m)
        return out

    def mask(self, frame: Frame, camera: CameraModel) -> np.ndarray:
        """(H, W) bool: pixels of ``frame`` whose return is the robot's own body."""
        self.pose_from_encoders()
        w, h = SELF_FILTER_SIZE_PX
        small = CameraModel(w, h, camera.fov_deg, camera.near_m, camera.far_m)
        drawn = capture(self.client, small, frame.world_from_camera, self.renderer).depth_m
        rows = np.minimum((np.arange(frame.height_px) * h) // frame.height_px, h - 1)
        cols = np.minimum((np.arange(frame.width_px) * w) // frame.width_px, w - 1)
        near = np.where(np.isfinite(drawn), drawn, np.float32(1e6)).astype(np.float32)
        grow = 2 * max(1, SELF_FILTER_GROW_PX * w // frame.width_px) + 1
        near = cv2.erode(near, np.ones((grow, grow), np.uint8))  # the nearest robot depth around each pixel
        robot_depth = near[np.ix_(rows, cols)]
        return (robot_depth < 1e5) & (frame.depth_m >= robot_depth - SELF_FILTER_MARGIN_M)

    def close(self) -> None:
        if p.isConnected(physicsClientId=self.client):
            p.disconnect(physicsClientId=self.client)


class SensedWorld:
    """The robot's world model (see the module docstring), with the seam's methods for the skills."""

    def __init__(self, scenario, robot, priors: tuple[SpeciesPrior, ...], bins, *,
                 clipper: Callable[[np.ndarray, float], None],
                 colour_tolerance: float = DetectorSettings().colour_tolerance, unknown: str = "hand-only") -> None:
        if unknown not in UNKNOWN_POLICIES:
            raise ValueError(f"unknown must be one of {', '.join(UNKNOWN_POLICIES)}, got {unknown!r}")
        self.unknown = unknown
        section = scenario.episode.working_section
        lo, hi = np.asarray(section.min_m, dtype=float), np.asarray(section.max_m, dtype=float)
        grid_lo = lo - GRID_MARGIN_M
        grid_lo[2] = 0.0
        self.map = OccupancyMap(grid_lo, hi + GRID_MARGIN_M)
        self.fine: OccupancyMap | None = None
        """The fine map round the fruit last looked at closely (:meth:`focus`), None before the first."""
        self._fine_at: tuple[np.ndarray, np.ndarray] | None = None  # (focus centre, first coarse voxel index)
        self.fine_serial = 0
        """Counts fine maps made: a planning world rebuilds when it moves."""
        self.hand_zone_m: np.ndarray | None = None
        """(k, 3) points the hand may enter unknown space near (``HAND_UNSEEN_M``); None: anywhere."""
        self._unseen_key: tuple | None = None
        self._unseen_boxes: tuple = ()
        self._leaf_version: int | None = None
        self._leaf_boxes: tuple = ()
        self._journal: list[tuple] = []
        """Every change of the evidence in order (a frame's rays, a ball cleared or marked), for a fine map to
        replay (the body's carving of unknown space is not kept: see :meth:`_blocked_of`)."""
        self.canopy_box = (lo - CANOPY_MARGIN_M, hi + CANOPY_MARGIN_M)
        self.foliage_pushable = not scenario.orchard.leaves.collide
        self.leaf_colour_rgb = tuple(scenario.orchard.leaves.colour_rgb)
        self.leaf_tolerance = FreeSpaceSettings().leaf_tolerance
        self.priors = tuple(priors)
        self.colour_tolerance = float(colour_tolerance)
        self.harvest = {s.name: s.detachment.method for s in scenario.species}
        self.robot = robot
        self.bins = list(bins)
        self.fruit: list[FruitTrack] = []
        self._clipper = clipper
        self._self_filter = SelfFilter(robot)
        self._world: SensedPlanningWorld | None = None
        points = link_interior_points(robot.spec.urdf_path, sorted(BODY_LINKS), BODY_INSET_M, 0.5 * self.map.settings.voxel_m)
        self._body_links = [robot.link_index(n) for n in sorted(BODY_LINKS)]  # the self filter's model has the same
        self._body_points = [points[n] for n in sorted(BODY_LINKS)]
        self._body_q: np.ndarray | None = None

    starts_unknown = True
    """The map holds nothing before the first look: the episode surveys before the arm moves."""

    # --- sensing --------------------------------------------------------------------------------------

    def integrate_survey(self, survey: Survey, camera: CameraModel) -> None:
        """Fuse every frame of a platform survey with what perception found in it."""
        for frame, found in zip(survey.frames, survey.per_camera, strict=True):
            self.integrate(frame, camera, found)

    def focus(self, centre_m: np.ndarray) -> None:
        """The robot is about to look closely at the fruit expected at ``centre_m``: from now on frames are
        also fused into a fine map round it (a new one unless it is the same fruit as the last focus's)."""
        c = np.asarray(centre_m, dtype=float)
        self.hand_zone_m = np.stack([c, self.robot.tcp_pose().position_m])
        if self._fine_at is not None and float(np.linalg.norm(self._fine_at[0] - c)) < FINE_SAME_FOCUS_M:
            return
        coarse = self.map
        v = coarse.settings.voxel_m
        first = np.clip(np.floor((c - FINE_HALF_M - coarse.min_m) / v), 0, coarse.shape).astype(int)
        end = np.clip(np.ceil((c + FINE_HALF_M - coarse.min_m) / v), 0, coarse.shape).astype(int)
        if np.any(end <= first):
            self.fine, self._fine_at = None, None
            self.fine_serial += 1
            return
        ratio = round(v / FINE_VOXEL_M)
        settings = OccupancySettings(voxel_m=v / ratio, pixel_stride=coarse.settings.pixel_stride)
        fine = OccupancyMap(coarse.min_m + first * v, coarse.min_m + end * v, settings)
        for what, *args in self._journal:
            getattr(fine, what)(*args)
        self.fine, self._fine_at = fine, (c, first)
        self.fine_serial += 1

    def integrate(self, frame: Frame, camera: CameraModel, percepts: list[Percept] | tuple[Percept, ...]) -> None:
        """Fuse one frame and what perception found in it: the maps, and the fruit tracks (new fruit join;
        a fruit the frame sees past is gone)."""
        self._apply("integrate_rays", rays_of(frame, self.map.settings, self.pixel_classes(frame),
                                              self.robot_pixels(frame, camera)))
        seen = set()
        for q in percepts:
            k = next((i for i, t in enumerate(self.fruit) if not t.gone and same_fruit(t.measurement, q.measurement)),
                     None)
            if k is None:
                self.fruit.append(FruitTrack(q.measurement))
                seen.add(len(self.fruit) - 1)
            else:
                self.fruit[k].measurement = q.measurement
                seen.add(k)
        for i, t in enumerate(self.fruit):
            if not t.gone and i not in seen and sees_past(frame, t.centre_m, t.radius_m) is True:
                t.gone = True

    def robot_pixels(self, frame: Frame, camera: CameraModel) -> np.ndarray:
        """(H, W) bool: the pixels of ``frame`` that show the robot itself (:class:`SelfFilter`)."""
        return self._self_filter.mask(frame, camera)

    def pixel_classes(self, frame: Frame) -> np.ndarray:
        """(H, W) class per pixel by colour: FRUIT where a species' colour, FOLIAGE where the leaves', else OTHER."""
        _, total = chromaticity(frame.rgb)
        out = np.full(frame.depth_m.shape, OTHER, dtype=np.uint8)
        leaf = (colour_distance(frame.rgb, self.leaf_colour_rgb) < self.leaf_tolerance) & (total > MIN_BRIGHTNESS)
        out[leaf] = FOLIAGE
        labels, _ = species_labels(frame.rgb, self.priors, self.colour_tolerance)
        out[labels >= 0] = FRUIT
        return out

    def track(self, fruit_id: int | None) -> FruitTrack | None:
        """The track of a fruit id (None for None or an id the model never gave out)."""
        return self.fruit[fruit_id] if fruit_id is not None and 0 <= fruit_id < len(self.fruit) else None

    def picked(self, fruit_id: int | None) -> None:
        """The robot took this fruit off its stem: its track is closed and its place is free."""
        t = self.track(fruit_id)
        if t is None:
            return
        t.gone = True
        self._apply("clear_ball", t.centre_m, t.radius_m + FRUIT_CARVE_MARGIN_M)

    def mark_contact(self, point_m: np.ndarray) -> None:
        """The hand met something at ``point_m`` the map did not hold: it is wood now (``CONTACT_MARK_M``),
        except near the robot's own platform (``MARK_OFF_PLATFORM_M``)."""
        lo, hi = self._self_filter.platform_boxes()
        outside = (lo - MARK_OFF_PLATFORM_M, hi + MARK_OFF_PLATFORM_M)
        if self._apply("mark_occupied_ball", np.asarray(point_m, dtype=float), CONTACT_MARK_M, outside):
            log.info("contact marked in the map at %s", np.round(point_m, 3).tolist())
        else:
            log.info("contact at %s not marked: at the robot's platform", np.round(point_m, 3).tolist())

    def body_moved(self) -> None:
        """Unknown space the arm's body is in now (points ``BODY_INSET_M`` inside its links, posed by its own
        model from the encoders) is free: the robot has been there. Once a joint moved ``BODY_MOVED_RAD``."""
        q = self.robot.arm_q()
        if self._body_q is not None and float(np.max(np.abs(q - self._body_q))) < BODY_MOVED_RAD:
            return
        self._body_q = q
        poses = self._self_filter.world_from_links(self._body_links)
        self.map.mark_free_unknown(np.concatenate([pts @ T[:3, :3].T + T[:3, 3]
                                                   for T, pts in zip(poses, self._body_points, strict=True)]))

    def _apply(self, what: str, *args):
        """Change the evidence: the coarse map's method ``what`` on ``args`` (its result), the fine map's too,
        and the change kept for the fine maps to come."""
        self._journal.append((what, *args))
        if self.fine is not None:
            getattr(self.fine, what)(*args)
        return getattr(self.map, what)(*args)

    def blocked(self) -> np.ndarray:
        """The planner's obstacle voxels of the coarse map (see the module docstring), the fine map's box
        included (:meth:`obstacle_boxes` replaces it there)."""
        return self._blocked_of(self.map, self.map.unknown())

    def fine_blocked(self) -> np.ndarray | None:
        """The planner's obstacle voxels of the fine map (None without one). Unknown there where the coarse
        map's voxel is unknown too (the body's carving, kept in the coarse map only)."""
        if self.fine is None:
            return None
        ratio = round(self.map.settings.voxel_m / self.fine.settings.voxel_m)
        unknown = self.map.unknown()[self._fine_in_coarse()]
        unknown = unknown.repeat(ratio, axis=0).repeat(ratio, axis=1).repeat(ratio, axis=2)
        return self._blocked_of(self.fine, self.fine.unknown() & unknown)

    def _fine_in_coarse(self) -> tuple[slice, slice, slice]:
        """The coarse map's voxels the fine map's box covers."""
        ratio = round(self.map.settings.voxel_m / self.fine.settings.voxel_m)
        first = self._fine_at[1]
        end = first + np.asarray(self.fine.shape) // ratio
        return tuple(slice(int(a), int(b)) for a, b in zip(first, end, strict=True))

    def obstacle_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) world corners of boxes covering the planner's obstacle voxels: the coarse map's outside
        the fine map's box, the fine map's inside it."""
        coarse = self.blocked()
        out = []
        if self.fine is not None:
            out.append((self.fine, self.fine_blocked()))
            coarse[self._fine_in_coarse()] = False
        out.append((self.map, coarse))
        lo_m, hi_m = [], []
        for m, mask in out:
            lo, hi = boxes(mask)
            lo_m.append(m.min_m + lo * m.settings.voxel_m)
            hi_m.append(m.min_m + hi * m.settings.voxel_m)
        return np.concatenate(lo_m), np.concatenate(hi_m)

    def _blocked_of(self, m: OccupancyMap, unknown: np.ndarray) -> np.ndarray:
        """Obstacle voxels of map ``m`` (see the module docstring), ``unknown`` its voxels no camera saw."""
        occupied = m.occupied()
        cls = m.majority_class()
        solid = occupied & (cls != FOLIAGE) if self.foliage_pushable else occupied
        balls = np.zeros(m.shape, dtype=bool)
        around = np.zeros(m.shape, dtype=bool)
        for t in self.fruit:
            if t.gone:
                continue
            for mask, radius in ((balls, t.radius_m + FRUIT_CARVE_MARGIN_M), (around, t.radius_m + UNGROWN_NEAR_FRUIT_M)):
                idx = m.ball_indices(t.centre_m, radius)
                if idx is not None:
                    mask[idx] = True
        wood = solid & (cls != FRUIT) & ~balls
        out = ndimage.binary_dilation(wood, structure=np.ones((3, 3, 3), dtype=bool)) & ~around
        out |= solid
        if self.unknown == "occupied":
            out |= m.region(*self.canopy_box) & unknown
        out &= ~balls
        return out

    def unseen_cells(self, hand: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The boxes of unknown canopy space of the "hand-only" policy: (lo, hi) world corners, in cells of
        ``UNSEEN_CELL_VOXELS`` (none under the other policies). ``hand``: only those the hand avoids too
        (farther than ``HAND_UNSEEN_M`` from every point of :attr:`hand_zone_m`); else the rest, which only
        the arm avoids."""
        if self.unknown != "hand-only":
            return np.zeros((0, 3)), np.zeros((0, 3))
        key = (self.map.version, self.map.carves, None if self.hand_zone_m is None else self.hand_zone_m.tobytes())
        if self._unseen_key != key:
            self._unseen_key, self._unseen_boxes = key, self._unseen_boxes_now()
        return self._unseen_boxes[hand]

    def _unseen_boxes_now(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """(the arm's boxes, the hand's boxes) of :meth:`unseen_cells`, from the map as it is."""
        m, k = self.map, UNSEEN_CELL_VOXELS
        cells = cell_blocks(m.region(*self.canopy_box) & m.unknown(), k).sum(axis=(1, 3, 5)) * 2 > k ** 3
        n = np.array(cells.shape)
        cell_m = k * m.settings.voxel_m
        near = np.ones(cells.shape, dtype=bool)
        if self.hand_zone_m is not None:
            near[:] = False
            reach_m = HAND_UNSEEN_M + 0.5 * np.sqrt(3) * cell_m  # some of the cell within the radius
            for point in self.hand_zone_m:
                first = np.clip(np.floor((point - reach_m - m.min_m) / cell_m), 0, n).astype(int)
                end = np.clip(np.ceil((point + reach_m - m.min_m) / cell_m), 0, n).astype(int)
                if np.any(end <= first):
                    continue
                centres = m.min_m + (first + np.stack(np.indices(end - first), axis=-1) + 0.5) * cell_m
                near[first[0]:end[0], first[1]:end[1], first[2]:end[2]] |= (
                    np.linalg.norm(centres - point, axis=-1) <= reach_m)

        def world(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return m.min_m + lo * cell_m, m.min_m + hi * cell_m

        return world(*boxes(cells & near)), world(*boxes(cells & ~near))

    def leaf_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) world corners of boxes covering the canopy's voxels whose hits are foliage, which
        ``LEAVES_KEEP_OUT_LINKS`` avoid under "hand-only" (none otherwise, or where leaves collide)."""
        m, k = self.map, LEAF_CELL_VOXELS
        if self.unknown != "hand-only" or not self.foliage_pushable:
            return np.zeros((0, 3)), np.zeros((0, 3))
        if self._leaf_version != m.version:  # carving the unknown leaves the leaves as they are
            leaves = m.region(*self.canopy_box) & m.occupied() & (m.majority_class() == FOLIAGE)
            lo, hi = boxes(cell_blocks(leaves, k).any(axis=(1, 3, 5)))
            cell_m = k * m.settings.voxel_m
            self._leaf_version, self._leaf_boxes = m.version, (m.min_m + lo * cell_m, m.min_m + hi * cell_m)
        return self._leaf_boxes

    # --- the seam's questions -------------------------------------------------------------------------

    def fruit_id_at(self, centre_m: np.ndarray) -> int | None:
        """The track whose fruit is at ``centre_m`` (within its radius), else None."""
        c = np.asarray(centre_m, dtype=float)
        best, best_d = None, np.inf
        for i, t in enumerate(self.fruit):
            d = float(np.linalg.norm(t.centre_m - c))
            if not t.gone and d < max(t.radius_m, 0.02) and d < best_d:
                best, best_d = i, d
        return best

    target_body_at = fruit_id_at

    def fruit_touching_robot(self) -> tuple[int, ...]:
        """The fruit balls the robot, at its encoders' posture and hand shape, presses into (within the
        planning clearance): soft contacts the next motion may start from."""
        from planning.pybullet_checker import CollisionChecker

        checker = CollisionChecker(self.robot.client, self.robot, None, world=self.planning_world())
        try:
            contacts = checker.contacts(self.robot.arm_q())
        finally:
            checker.close()
        return tuple(sorted({other for _, other in contacts if isinstance(other, int) and other >= 0}))

    def neighbours_of(self, centre_m: np.ndarray, within_m: float) -> tuple[int, ...]:
        c = np.asarray(centre_m, dtype=float)
        return tuple(i for i, t in enumerate(self.fruit) if not t.gone
                     and 1e-3 < float(np.linalg.norm(t.centre_m - c)) < within_m)

    def obstacles(self) -> None:
        """Every body of the sensed planning world counts (the map boxes, the ground, the fruit balls)."""
        return None

    def planning_world(self, clearance_m: float | None = None) -> SensedPlanningWorld:
        if self._world is None:
            self._world = SensedPlanningWorld.build(self, DEFAULT_CLEARANCE_M if clearance_m is None else clearance_m)
        return self._world

    def needs_clip(self, fruit_id: int | None) -> bool:
        """Whether the species of the fruit (as perceived) is harvested by cutting its stem."""
        t = self.track(fruit_id)
        return t is not None and self.harvest.get(t.measurement.species) == "clip"

    def clip_stem(self, fruit_id: int | None) -> None:
        """The clipper cuts where the hand holds the fruit: at the point between the fingers."""
        t = self.track(fruit_id)
        self._clipper(self.robot.tcp_pose().position_m if t is None else t.centre_m, CLIPPER_REACH_M)

    def close(self) -> None:
        self._self_filter.close()
        if self._world is not None:
            self._world.close()
            self._world = None


class SensedPlanningWorld(PlanningWorld):
    """A planning world (the twin and what it must not touch on a DIRECT client of its own) built from a
    :class:`SensedWorld`: the flat ground, the ground bins of the layout, the map's blocked voxels as
    boxes and the perceived fruit as balls. :meth:`refresh` rebuilds it when the map or the fruit changed."""

    @classmethod
    def build(cls, model: SensedWorld, clearance_m: float) -> SensedPlanningWorld:
        client = p.connect(p.DIRECT)
        p.setPhysicsEngineParameter(contactBreakingThreshold=DEFAULT_DISTANCE_RANGE_M, physicsClientId=client)
        robot = model.robot
        pos, orn = base_link_frame(robot.client, robot.body_id)
        twin = load_twin(client, robot.spec.urdf_path, pos, orn)
        sim_body_of = {cls._ground(client, clearance_m): GROUND}
        sim_body_of.update({body: GROUND_BIN for body, _ in cls._ground_bins(client, model.bins, clearance_m)})
        p.setPhysicsEngineParameter(contactBreakingThreshold=BULLET_CONTACT_BREAKING_THRESHOLD_M,
                                    physicsClientId=client)
        world = cls(client, robot, twin, clearance_m, sim_body_of, {})
        world.keep_out_links = ARM_LINKS if model.unknown == "hand-only" else frozenset()
        world.leaves_keep_out_links = LEAVES_KEEP_OUT_LINKS if model.unknown == "hand-only" else frozenset()
        world.distance_range_m = DEFAULT_DISTANCE_RANGE_M
        world.model = model
        world._built = None
        world._map_bodies: list[int] = []
        world._fruit_bodies: dict[int, int] = {}
        world._unseen_bodies: list[int] = []
        world._unseen = None
        world._unseen_at = None
        world.refresh()
        return world

    def refresh(self) -> None:
        """Rebuild the map boxes and the fruit balls if the map's evidence or the fruit tracks changed since,
        and the unseen cells' boxes if those cells changed (the arm carves unknown space as it moves)."""
        model = self.model
        m = model.map
        fine = model.fine
        key = (m.version, m.carves if model.unknown == "occupied" else 0, model.fine_serial, fine.version if fine else 0,
               tuple((i, t.gone, tuple(np.round(t.centre_m, 4))) for i, t in enumerate(model.fruit)))
        if key != self._built:
            self._remove(self._map_bodies + list(self._fruit_bodies.values()))
            self._map_bodies, self._fruit_bodies = [], {}
            lo, _ = corners = model.obstacle_boxes()
            self._map_bodies = self._add_boxes(*corners, MAP_OBSTACLE)
            for i, t in enumerate(model.fruit):
                if t.gone:
                    continue
                shape = p.createCollisionShape(p.GEOM_SPHERE, radius=t.radius_m + self.clearance_m,
                                               physicsClientId=self.client)
                body = self._static(self.client, shape, t.centre_m)
                self._fruit_bodies[i] = body
                self.sim_body_of[body] = i
            self._built = key
            self.refreshes += 1
            log.debug("sensed planning world: %d map boxes in %d bodies, %d fruit", len(lo), len(self._map_bodies),
                      len(self._fruit_bodies))
        zone = None if model.hand_zone_m is None else model.hand_zone_m.tobytes()
        if (m.version, m.carves, zone) != self._unseen_at:
            self._unseen_at = (m.version, m.carves, zone)
            cells = model.unseen_cells() + model.unseen_cells(hand=True) + model.leaf_boxes()
            if self._unseen is None or not all(np.array_equal(a, b) for a, b in zip(cells, self._unseen, strict=True)):
                self._remove(self._unseen_bodies)
                self._unseen_bodies = (self._add_boxes(*cells[:2], UNSEEN, keep_out=GROUP_KEEP_OUT)
                                       + self._add_boxes(*cells[2:4], UNSEEN)
                                       + self._add_boxes(*cells[4:], UNSEEN, keep_out=GROUP_LEAVES_KEEP_OUT))
                self._unseen = cells

    def _remove(self, bodies: list[int]) -> None:
        for body in bodies:
            p.removeBody(body, physicsClientId=self.client)
            self.sim_body_of.pop(body, None)

    def _add_boxes(self, lo_m: np.ndarray, hi_m: np.ndarray, sim_id: int, keep_out: int = 0) -> list[int]:
        """Boxes with world corners ``lo_m``/``hi_m``, grown by the clearance, as compounds of nearby boxes
        going by ``sim_id``; ``keep_out``: a keep-out group (met only by :attr:`keep_out_links`, or for
        GROUP_LEAVES_KEEP_OUT :attr:`leaves_keep_out_links`), 0 for none. The new bodies."""
        client = self.client
        bodies = []
        centres = 0.5 * (lo_m + hi_m)
        halves = 0.5 * (hi_m - lo_m) + self.clearance_m
        for group in spatial_groups(centres, np.arange(len(centres)), MAX_COMPOUND_CHILDREN):
            if len(group) == 0:
                continue
            origin = centres[group].mean(axis=0)
            shape = p.createCollisionShapeArray(
                shapeTypes=[p.GEOM_BOX] * len(group), halfExtents=halves[group].tolist(),
                collisionFramePositions=(centres[group] - origin).tolist(), physicsClientId=client)
            body = self._static(client, shape, origin)
            if keep_out:
                p.setCollisionFilterGroupMask(body, -1, keep_out, KEEP_OUT_MASKS[keep_out], physicsClientId=client)
            bodies.append(body)
            self.sim_body_of[body] = sim_id
        return bodies
