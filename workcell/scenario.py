"""Scenario files: TOML loaded strictly into frozen, documented dataclasses.

A scenario describes one harvesting job: the orchard (kind, geometry, fruit count), the species with
their size, shape, density and detachment distributions, the grading rule and its bins, the robot
platform pose, the cameras, the physics step and the planner / strategy / episode options.

Loading is strict: an unknown key, a wrong type, a NaN, a negative size, ``min > max``, an empty list,
a grading rule with gaps or overlaps, overlapping bins or a platform inside the canopy all raise
:class:`~workcell.errors.InputError` naming the file and the dotted field. Every length is in metres,
every angle in radians unless the name says ``_deg``; all positions are in the world frame (z up,
ground at z = 0; the platform faces +x toward the canopy in the shipped scenarios).
"""

from __future__ import annotations

import math
import tomllib
import types
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from workcell.errors import InputError

Vec3 = tuple[float, float, float]
RGB = tuple[float, float, float]


def _spec(default: Any = MISSING, *, gt: float | None = None, ge: float | None = None,
          lt: float | None = None, le: float | None = None) -> Any:
    """A dataclass field with numeric bounds that the loader enforces (``gt`` = strictly greater, ...)."""
    meta = {k: v for k, v in (("gt", gt), ("ge", ge), ("lt", lt), ("le", le)) if v is not None}
    return field(default=default, metadata=meta)


class _Context:
    """Where a value came from: the file and the dotted path of the table being read."""

    def __init__(self, source: str, prefix: str = "") -> None:
        self.source = source
        self.prefix = prefix

    def child(self, key: str | int) -> _Context:
        if isinstance(key, int):
            return _Context(self.source, f"{self.prefix}[{key}]")
        return _Context(self.source, f"{self.prefix}.{key}" if self.prefix else key)

    def fail(self, problem: str, key: str | None = None) -> typing.NoReturn:
        where = self.child(key).prefix if key else self.prefix
        raise InputError(self.source, where or None, problem)


# --- distributions -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Distribution:
    """A scalar distribution: ``normal`` (truncated to [min, max]), ``uniform`` on [min, max], or ``constant``.

    Written in TOML as an inline table, e.g. ``{ kind = "normal", mean = 0.073, std = 0.007,
    min = 0.0587, max = 0.0925 }``. The truncation keeps every draw inside the published range.
    """

    kind: Literal["normal", "uniform", "constant"]
    """Shape of the distribution."""
    min: float
    """Smallest value ever drawn (for ``constant``: the value; ``max`` must equal it)."""
    max: float
    """Largest value ever drawn."""
    mean: float | None = None
    """Mean of the untruncated normal (``normal`` only)."""
    std: float | None = _spec(None, gt=0.0)
    """Standard deviation of the untruncated normal (``normal`` only, > 0)."""

    def _validate(self, ctx: _Context) -> None:
        if self.min > self.max:
            ctx.fail(f"min {self.min:g} is above max {self.max:g}", "min")
        if self.kind == "normal":
            if self.mean is None or self.std is None:
                ctx.fail("a normal distribution needs mean and std", "mean" if self.mean is None else "std")
            if not self.min <= self.mean <= self.max:
                ctx.fail(f"mean {self.mean:g} lies outside [min, max] = [{self.min:g}, {self.max:g}]", "mean")
            if self.min == self.max:
                ctx.fail("a normal distribution needs min < max (use kind = \"constant\")", "max")
        else:
            for name in ("mean", "std"):
                if getattr(self, name) is not None:
                    ctx.fail(f"only a normal distribution takes {name}", name)
            if self.kind == "constant" and self.min != self.max:
                ctx.fail("a constant has min == max", "max")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws from ``rng`` (truncated normal by rejection, so the stream stays reproducible)."""
        if self.kind == "constant":
            return np.full(n, self.min)
        if self.kind == "uniform":
            return rng.uniform(self.min, self.max, size=n)
        out = np.empty(0)
        while out.size < n:
            draw = rng.normal(self.mean, self.std, size=max(8, 2 * (n - out.size)))
            out = np.concatenate([out, draw[(draw >= self.min) & (draw <= self.max)]])
        return out[:n]

    def expected_mean_std(self) -> tuple[float, float]:
        """Mean and standard deviation of the distribution as truncated (for statistics checks)."""
        if self.kind == "constant":
            return self.min, 0.0
        if self.kind == "uniform":
            return 0.5 * (self.min + self.max), (self.max - self.min) / math.sqrt(12.0)
        from scipy.stats import truncnorm

        a, b = (self.min - self.mean) / self.std, (self.max - self.mean) / self.std
        dist = truncnorm(a, b, loc=self.mean, scale=self.std)
        return float(dist.mean()), float(dist.std())


# --- sections ------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class PhysicsConfig:
    """The physics engine's settings."""

    time_step_s: float = _spec(1.0 / 240.0, gt=0.0, le=0.05)
    """Fixed physics time step (s)."""
    solver_iterations: int = _spec(50, ge=1, le=1000)
    """Constraint-solver iterations per step (more: stiffer contacts and stems, slower steps)."""


@dataclass(frozen=True, kw_only=True)
class FruitingWallConfig:
    """Geometry of an apple tall-spindle fruiting wall: a row of trees along y at ``row_x_m``."""

    row_x_m: float
    """x of the row's centre line (the trunks)."""
    tree_spacing_m: float = _spec(0.9, gt=0.2)
    """Distance between trunks along the row."""
    row_length_m: float = _spec(3.6, gt=0.0)
    """Length of row built, centred on y = 0 (trees outside the reach window only occlude)."""
    tree_height_m: float = _spec(3.5, gt=0.5, le=6.0)
    """Height of each trunk above the ground."""
    trunk_radius_m: float = _spec(0.045, gt=0.0, le=0.3)
    """Trunk radius at the ground (tapers to a third of that at the top)."""
    canopy_depth_m: float = _spec(0.8, gt=0.0, le=2.0)
    """Full depth of the canopy across the row (x): branches reach half of it each side."""
    lowest_branch_m: float = _spec(0.6, gt=0.0)
    """Height of the lowest scaffold branch."""
    branch_spacing_m: float = _spec(0.16, gt=0.02)
    """Mean vertical distance between branches along a trunk."""
    branch_radius_m: float = _spec(0.012, gt=0.0, le=0.1)
    """Radius of a branch at the trunk (tapers to half at its tip)."""


@dataclass(frozen=True, kw_only=True)
class RoundCanopyConfig:
    """Geometry of a citrus tree with a round (spherical) crown."""

    tree_x_m: float
    """x of the trunk (the tree stands at y = 0)."""
    crown_radius_m: float = _spec(1.5, gt=0.2, le=4.0)
    """Radius of the crown."""
    crown_centre_z_m: float = _spec(2.0, gt=0.0)
    """Height of the crown's centre above the ground."""
    trunk_radius_m: float = _spec(0.08, gt=0.0, le=0.5)
    """Radius of the trunk."""
    branch_radius_m: float = _spec(0.01, gt=0.0, le=0.1)
    """Radius of a fruiting twig (scaffold limbs are three times thicker)."""
    fruit_depth_m: tuple[float, float] = (-0.08, 0.03)
    """Range of a fruit centre's radial offset from the crown surface (negative: inside the foliage)."""


@dataclass(frozen=True, kw_only=True)
class LeafConfig:
    """Leaf clusters: green flattened ellipsoids that occlude the camera."""

    clusters: int = _spec(160, ge=0, le=5000)
    """Number of leaf clusters in the scene."""
    size_m: tuple[float, float, float] = (0.16, 0.11, 0.05)
    """Full extents of one cluster (length, width, thickness); each drawn at 70-130 %."""
    collide: bool = False
    """Whether leaf clusters are collision bodies (False: soft foliage, seen but pushed through)."""
    colour_rgb: RGB = (0.16, 0.42, 0.12)
    """Leaf colour (0-1 RGB): green, far from every fruit colour."""
    keep_fruit_centres_visible: bool = True
    """Keep each fruit's centre in sight of the platform camera (leaves then occlude only partly)."""


@dataclass(frozen=True, kw_only=True)
class OrchardConfig:
    """What the orchard is and how much fruit it carries."""

    kind: Literal["fruiting_wall", "round_canopy"]
    """``fruiting_wall`` (apple tall spindle) or ``round_canopy`` (citrus)."""
    fruit_count: int = _spec(MISSING, ge=1, le=500)
    """Fruit placed inside the working section (``episode.working_section``)."""
    fruiting_wall: FruitingWallConfig | None = None
    """Geometry when ``kind = "fruiting_wall"``."""
    round_canopy: RoundCanopyConfig | None = None
    """Geometry when ``kind = "round_canopy"``."""
    leaves: LeafConfig = field(default_factory=LeafConfig)
    """Leaf clusters."""
    wood_colour_rgb: RGB = (0.40, 0.26, 0.13)
    """Colour of trunks and branches (0-1 RGB): brown."""
    ground_colour_rgb: RGB = (0.45, 0.42, 0.38)
    """Colour of the ground plane (0-1 RGB): bare soil / grey."""
    fruit_clearance_m: float = _spec(0.012, ge=0.0, le=0.2)
    """Least gap between a fruit and another fruit, a branch or a trunk at build time."""

    def _validate(self, ctx: _Context) -> None:
        if self.kind == "fruiting_wall" and self.fruiting_wall is None:
            ctx.fail("kind = \"fruiting_wall\" needs an [orchard.fruiting_wall] table", "fruiting_wall")
        if self.kind == "round_canopy" and self.round_canopy is None:
            ctx.fail("kind = \"round_canopy\" needs an [orchard.round_canopy] table", "round_canopy")
        other = "round_canopy" if self.kind == "fruiting_wall" else "fruiting_wall"
        if getattr(self, other) is not None:
            ctx.fail(f"given, but kind is \"{self.kind}\"", other)


@dataclass(frozen=True, kw_only=True)
class MassModel:
    """How a fruit's mass follows from its drawn size.

    ``density``: mass = density x ellipsoid volume. ``linear_diameter``: mass = intercept + slope x
    diameter (+ normal noise), the published regression for oranges; density is then mass / volume.
    """

    kind: Literal["density", "linear_diameter"] = "density"
    """Which model."""
    intercept_kg: float = 0.0
    """``linear_diameter``: mass at zero diameter (kg)."""
    slope_kg_per_m: float = 0.0
    """``linear_diameter``: mass per metre of diameter (kg/m)."""
    noise_kg: float = _spec(0.0, ge=0.0)
    """``linear_diameter``: standard deviation of the residual (kg)."""


@dataclass(frozen=True, kw_only=True)
class DetachmentConfig:
    """How the fruit comes off: thresholds of the stem and the method the harvest uses."""

    method: Literal["pull", "clip"]
    """``pull``: the hand pulls / twists it off; ``clip``: the stem is cut (fresh-market citrus)."""
    pull_force_n: Distribution
    """Tension at the stem's attachment that breaks it (N)."""
    twist_torque_nm: Distribution
    """Torque about the stem axis that breaks it (N m)."""


@dataclass(frozen=True, kw_only=True)
class SpeciesConfig:
    """One fruit species: what the camera may know (name, colour, density prior) and the drawn truth."""

    name: str
    """Species name (``apple``, ``orange``, ``mandarin``, ``lemon``, ...)."""
    colour_rgb: RGB
    """Skin colour (0-1 RGB). Known to the robot as a prior."""
    fraction: float = _spec(MISSING, gt=0.0, le=1.0)
    """Share of the fruit count (the fractions of all species sum to 1)."""
    diameter_m: Distribution = MISSING
    """Largest equatorial diameter (m); the grading rule applies to it."""
    aspect_ratio: Distribution = MISSING
    """Height along the stem axis divided by the diameter (<1 oblate, >1 elongated)."""
    equatorial_ratio: Distribution = field(
        default_factory=lambda: Distribution("uniform", 0.96, 1.0))
    """Smaller over larger equatorial diameter (how far from round the cross-section is)."""
    density_kg_m3: Distribution = MISSING
    """Flesh density (kg/m3). Its mean is the robot's prior for weight estimates."""
    mass_model: MassModel = field(default_factory=MassModel)
    """How mass follows from the size."""
    detachment: DetachmentConfig = MISSING
    """Stem thresholds and harvest method."""
    stem_length_m: Distribution = MISSING
    """Length of the stem from its attachment to the top of the fruit (m)."""
    colour_jitter: float = _spec(0.04, ge=0.0, le=0.3)
    """Per-fruit random change of each colour channel (uniform +-), for natural variation."""


@dataclass(frozen=True, kw_only=True)
class GradeConfig:
    """One grade of the rule: fruit with ``min_diameter_m <= diameter < max_diameter_m``, and its bin."""

    label: str
    """Grade label written into results (e.g. ``"138-113"``)."""
    min_diameter_m: float = _spec(MISSING, ge=0.0)
    """Smallest diameter in this grade (inclusive)."""
    max_diameter_m: float = _spec(MISSING, gt=0.0)
    """Largest diameter (exclusive)."""
    rack_slot: int | None = _spec(None, ge=1, le=4)
    """Slot 1-4 of the robot's grading rack (links ``bin_1`` .. ``bin_4`` on the lift carriage): the bin
    rides with the lift, so a fruit is dropped at the height it was picked. Give this or ``bin_position_m``."""
    bin_position_m: Vec3 | None = None
    """A ground bin instead: the centre of its floor (world), on a pedestal beside the platform."""
    bin_size_m: Vec3 = (0.30, 0.30, 0.25)
    """Outer extents of a ground bin (x, y, wall height)."""

    def _validate(self, ctx: _Context) -> None:
        if self.min_diameter_m >= self.max_diameter_m:
            ctx.fail(f"min_diameter_m {self.min_diameter_m:g} is not below max_diameter_m "
                     f"{self.max_diameter_m:g}", "min_diameter_m")
        if (self.rack_slot is None) == (self.bin_position_m is None):
            ctx.fail("give either rack_slot (a bin on the lift carriage) or bin_position_m (a ground bin)",
                     "rack_slot")
        if any(s <= 0 for s in self.bin_size_m):
            ctx.fail("every bin extent must be > 0", "bin_size_m")


@dataclass(frozen=True, kw_only=True)
class GradingConfig:
    """The size-grading rule: contiguous, non-overlapping diameter ranges, one bin per grade."""

    rule: str
    """Which published rule the grades follow (free text, stated in the file)."""
    grades: tuple[GradeConfig, ...]
    """Grades in increasing diameter; each range starts where the previous one ends."""
    bin_colour_rgb: RGB = (0.15, 0.30, 0.65)
    """Bin colour (0-1 RGB): blue plastic."""

    def _validate(self, ctx: _Context) -> None:
        labels = [g.label for g in self.grades]
        for i, label in enumerate(labels):
            if label in labels[:i]:
                ctx.child("grades").child(i).fail(f"duplicate grade label {label!r}", "label")
        for i in range(1, len(self.grades)):
            prev, cur = self.grades[i - 1], self.grades[i]
            if not math.isclose(cur.min_diameter_m, prev.max_diameter_m, abs_tol=1e-9):
                kind = "gap" if cur.min_diameter_m > prev.max_diameter_m else "overlap"
                ctx.child("grades").child(i).fail(
                    f"{kind} between {prev.max_diameter_m:g} and {cur.min_diameter_m:g} m after grade "
                    f"{prev.label!r}: grades must be contiguous in increasing diameter", "min_diameter_m")
        for i, a in enumerate(self.grades):
            for j in range(i):
                b = self.grades[j]
                if a.rack_slot is not None and a.rack_slot == b.rack_slot:
                    ctx.child("grades").child(i).fail(
                        f"rack slot {a.rack_slot} is already the bin of grade {b.label!r}", "rack_slot")
                if a.bin_position_m is None or b.bin_position_m is None:
                    continue
                if _boxes_overlap_xy(a.bin_position_m, a.bin_size_m, b.bin_position_m, b.bin_size_m):
                    ctx.child("grades").child(i).fail(
                        f"bin overlaps the bin of grade {b.label!r}", "bin_position_m")

    def grade_of(self, diameter_m: float) -> str:
        """The label of the grade holding ``diameter_m`` (below the first: the first; above: the last)."""
        for grade in self.grades:
            if diameter_m < grade.max_diameter_m:
                return grade.label
        return self.grades[-1].label


def _boxes_overlap_xy(pa: Vec3, sa: Vec3, pb: Vec3, sb: Vec3) -> bool:
    return (abs(pa[0] - pb[0]) < 0.5 * (sa[0] + sb[0])) and (abs(pa[1] - pb[1]) < 0.5 * (sa[1] + sb[1]))


@dataclass(frozen=True, kw_only=True)
class PlatformConfig:
    """The robot platform (base of the lift); the robot faces its local +x."""

    position_m: Vec3 = (0.0, 0.0, 0.0)
    """Base position (world); z is normally 0 (on the ground)."""
    yaw_rad: float = 0.0
    """Rotation about z; 0 faces +x."""
    footprint_radius_m: float = _spec(0.35, gt=0.0, le=3.0)
    """Radius of the platform's footprint, kept clear of the canopy."""


@dataclass(frozen=True, kw_only=True)
class CameraConfig:
    """A pinhole RGB-D camera. The platform camera has a pose; the wrist camera rides the robot's
    ``wrist_camera_optical`` link, so its pose fields are left out."""

    width_px: int = _spec(640, ge=8, le=4096)
    """Image width (pixels)."""
    height_px: int = _spec(480, ge=8, le=4096)
    """Image height (pixels)."""
    fov_deg: float = _spec(60.0, gt=1.0, lt=170.0)
    """Vertical field of view (degrees)."""
    near_m: float = _spec(0.05, gt=0.0)
    """Near clipping distance."""
    far_m: float = _spec(4.0, gt=0.0)
    """Far clipping distance."""
    position_m: Vec3 | None = None
    """Camera centre (world) of ``world_from_camera``; platform camera only."""
    look_at_m: Vec3 | None = None
    """Point the optical axis passes through (world); platform camera only."""
    up_m: Vec3 = (0.0, 0.0, 1.0)
    """World direction that appears up in the image."""
    stack_heights_m: tuple[float, ...] | None = None
    """Platform camera only: identical cameras on a vertical mast at these heights (m above ground),
    each tilted like the one given by ``position_m`` -> ``look_at_m``; the survey captures every one.
    A fruiting wall is 3 m tall and a camera 0.4-1.2 m from the fruit sees only about 1 m of it."""

    def poses(self) -> list[tuple[Vec3, Vec3]]:
        """(position_m, look_at_m) of every camera of this entry (one, or one per stack height)."""
        if self.position_m is None or self.look_at_m is None:
            return []
        if not self.stack_heights_m:
            return [(self.position_m, self.look_at_m)]
        dz = self.look_at_m[2] - self.position_m[2]
        return [((self.position_m[0], self.position_m[1], h), (self.look_at_m[0], self.look_at_m[1], h + dz))
                for h in self.stack_heights_m]

    def _validate(self, ctx: _Context) -> None:
        if self.stack_heights_m is not None:
            if self.position_m is None:
                ctx.fail("stack_heights_m needs position_m and look_at_m", "stack_heights_m")
            for i, h in enumerate(self.stack_heights_m):
                if h <= 0.0:
                    ctx.child("stack_heights_m").fail(f"{h:g} must be above the ground (> 0)", i)
        if self.near_m >= self.far_m:
            ctx.fail(f"near_m {self.near_m:g} is not below far_m {self.far_m:g}", "near_m")
        if (self.position_m is None) != (self.look_at_m is None):
            ctx.fail("give both position_m and look_at_m, or neither",
                     "look_at_m" if self.look_at_m is None else "position_m")
        if self.position_m is not None:
            axis = np.subtract(self.look_at_m, self.position_m)
            if np.linalg.norm(axis) < 1e-6:
                ctx.fail("look_at_m equals position_m", "look_at_m")
            if np.linalg.norm(np.cross(axis, self.up_m)) < 1e-6 * np.linalg.norm(axis) * max(
                    np.linalg.norm(self.up_m), 1e-12):
                ctx.fail("up_m is parallel to the optical axis", "up_m")


@dataclass(frozen=True, kw_only=True)
class CamerasConfig:
    """The two cameras."""

    platform: CameraConfig
    """Fixed camera on the platform, looking at the canopy (needs position_m and look_at_m)."""
    wrist: CameraConfig = field(default_factory=CameraConfig)
    """Camera on the hand (pose from the robot's ``wrist_camera_optical`` link)."""

    def _validate(self, ctx: _Context) -> None:
        if self.platform.position_m is None:
            ctx.child("platform").fail("the platform camera needs position_m and look_at_m", "position_m")
        if self.wrist.position_m is not None:
            ctx.child("wrist").fail("the wrist camera's pose comes from the robot; remove it", "position_m")


@dataclass(frozen=True, kw_only=True)
class PlannerConfig:
    """OMPL joint-space planning options."""

    name: str = "RRTConnect"
    """Planner name (RRTConnect, RRTstar, PRM, BITstar, KPIECE1)."""
    time_limit_s: float = _spec(1.0, gt=0.0, le=600.0)
    """Time budget per planning query."""
    simplify: bool = True
    """Shortcut and smooth the solution path."""
    try_direct: bool = True
    """Check the straight joint-space motion first and take it when it is free (no planner call)."""
    validity_resolution_m: float = _spec(0.005, gt=0.0, le=0.5)
    """Largest TCP motion between two collision checks along a motion."""
    max_joint_velocity_scale: float = _spec(0.5, gt=0.0, le=1.0)
    """Fraction of each joint's velocity limit used when timing a path."""
    max_acceleration_rad_s2: float = _spec(3.0, gt=0.0)
    """Joint acceleration limit used when timing a path (rad/s2, m/s2 for the lift)."""


@dataclass(frozen=True, kw_only=True)
class StrategyConfig:
    """Grasp-strategy options."""

    model: str | None = None
    """Path of a model JSON (relative to the scenario file); none: the shipped model."""


@dataclass(frozen=True, kw_only=True)
class WorkingSection:
    """An axis-aligned box (world) that the platform reaches; fruit are placed inside it."""

    min_m: Vec3
    """Lower corner."""
    max_m: Vec3
    """Upper corner."""

    def _validate(self, ctx: _Context) -> None:
        for axis, (lo, hi) in enumerate(zip(self.min_m, self.max_m, strict=True)):
            if lo >= hi:
                ctx.fail(f"min_m[{axis}] = {lo:g} is not below max_m[{axis}] = {hi:g}", "min_m")
        if self.min_m[2] < 0.0:
            ctx.fail("the working section starts below the ground", "min_m")

    def contains(self, point_m: np.ndarray, margin_m: float = 0.0) -> bool:
        p = np.asarray(point_m)
        return bool(np.all(p >= np.add(self.min_m, margin_m)) and np.all(p <= np.subtract(self.max_m, margin_m)))


@dataclass(frozen=True, kw_only=True)
class EpisodeConfig:
    """Options of a harvesting episode."""

    working_section: WorkingSection
    """Reach window of the platform (world); fruit are placed inside."""
    max_attempts: int = _spec(3, ge=1, le=20)
    """Grasp attempts per fruit before it is given up."""
    bruise_pressure_limit_pa: float = _spec(1.0e5, gt=0.0)
    """Contact pressure above which the fruit counts as damaged (Pa)."""
    grip_force_n: float = _spec(15.0, gt=0.0, le=500.0)
    """Grip force per finger (N)."""
    max_duration_s: float = _spec(600.0, gt=0.0)
    """Simulated time after which the episode stops."""
    wrist_sweep: bool = True
    """When the work list runs out: the wrist camera looks into the canopy from a few views in the aisle
    in front of it, across to the other side, for fruit the platform cameras never saw."""


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A whole scenario file."""

    name: str
    """Short name."""
    description: str
    """What the scenario is for."""
    orchard: OrchardConfig
    """Orchard kind, geometry and fruit count."""
    species: tuple[SpeciesConfig, ...]
    """Fruit species (at least one)."""
    grading: GradingConfig
    """Grading rule and bins."""
    camera: CamerasConfig
    """Platform and wrist cameras."""
    episode: EpisodeConfig
    """Episode options, including the working section."""
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    """Physics engine settings."""
    platform: PlatformConfig = field(default_factory=PlatformConfig)
    """Robot platform pose."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Motion-planner options."""
    strategy: StrategyConfig = field(default_factory=StrategyConfig)
    """Grasp-strategy options."""
    source: str = ""
    """The file this scenario came from (set by the loader, not written in TOML)."""

    def species_named(self, name: str) -> SpeciesConfig:
        for s in self.species:
            if s.name == name:
                return s
        raise KeyError(name)

    def grade_of(self, diameter_m: float) -> str:
        return self.grading.grade_of(diameter_m)

    def strategy_model_path(self) -> Path | None:
        """The strategy model path resolved against the scenario file's folder, or None (shipped)."""
        if self.strategy.model is None:
            return None
        path = Path(self.strategy.model)
        return path if path.is_absolute() or not self.source else Path(self.source).parent / path

    def _validate(self, ctx: _Context) -> None:
        names = [s.name for s in self.species]
        for i, name in enumerate(names):
            if name in names[:i]:
                ctx.child("species").child(i).fail(f"duplicate species name {name!r}", "name")
        total = sum(s.fraction for s in self.species)
        if not math.isclose(total, 1.0, abs_tol=1e-6):
            ctx.child("species").child(len(names) - 1).fail(
                f"species fractions sum to {total:g}, not 1", "fraction")
        self._validate_grades_cover_species(ctx)
        self._validate_platform(ctx)

    def _validate_grades_cover_species(self, ctx: _Context) -> None:
        lo, hi = self.grading.grades[0].min_diameter_m, self.grading.grades[-1].max_diameter_m
        for i, s in enumerate(self.species):
            d = s.diameter_m
            if d.min < lo or d.max >= hi:
                ctx.child("species").child(i).child("diameter_m").fail(
                    f"range [{d.min:g}, {d.max:g}] m is not covered by the grading rule [{lo:g}, {hi:g}) m",
                    "min" if d.min < lo else "max")

    def _validate_platform(self, ctx: _Context) -> None:
        px, py, _ = self.platform.position_m
        r = self.platform.footprint_radius_m
        o = self.orchard
        if o.kind == "fruiting_wall":
            w = o.fruiting_wall
            half_depth = 0.5 * o.fruiting_wall.canopy_depth_m
            half_length = 0.5 * w.row_length_m + half_depth
            gap = abs(px - w.row_x_m) - half_depth
            if gap < r and abs(py) < half_length + r:
                ctx.child("platform").fail(
                    f"platform footprint (radius {r:g} m at x = {px:g}) is inside the canopy "
                    f"(x = {w.row_x_m - half_depth:g}..{w.row_x_m + half_depth:g} m)", "position_m")
        else:
            c = o.round_canopy
            dist = math.hypot(px - c.tree_x_m, py)
            if dist < c.crown_radius_m + r:
                ctx.child("platform").fail(
                    f"platform footprint (radius {r:g} m) is inside the canopy: {dist:g} m from the trunk, "
                    f"crown radius {c.crown_radius_m:g} m", "position_m")
        for i, g in enumerate(self.grading.grades):
            if g.bin_position_m is None:
                continue
            if math.hypot(g.bin_position_m[0] - px, g.bin_position_m[1] - py) < 0.5 * min(g.bin_size_m[:2]):
                ctx.child("grading").child("grades").child(i).fail(
                    "the bin stands on the platform's centre", "bin_position_m")


# --- strict loading ------------------------------------------------------------------------------


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name (``apple``, ``citrus``) or a scenario TOML file by path."""
    from scenarios import shipped_path

    text = str(name_or_path)
    shipped = shipped_path(text) if ("/" not in text and not text.endswith(".toml")) else None
    path = shipped if shipped is not None else Path(text)
    source = str(path)
    if not path.is_file():
        hint = "" if path.suffix == ".toml" else " (and no shipped scenario has that name)"
        raise InputError(source, None, f"no such scenario file{hint}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, None, f"unreadable TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(source, None, f"cannot read the file: {exc}") from None
    if "source" in data:
        raise InputError(source, "source", "unknown key")
    scenario = _build(Scenario, data, _Context(source))
    return _replace_source(scenario, source)


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Build a scenario from an already-parsed TOML dictionary (same strict checks as the file loader)."""
    return _replace_source(_build(Scenario, data, _Context(source)), source)


def _replace_source(scenario: Scenario, source: str) -> Scenario:
    from dataclasses import replace

    return replace(scenario, source=source)


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _build(cls: type, data: Any, ctx: _Context) -> Any:
    if not isinstance(data, dict):
        ctx.fail(f"expected a table, got {_type_name(data)}")
    known = {f.name for f in fields(cls) if f.name != "source"}
    for key in data:
        if key not in known:
            ctx.fail("unknown key", key)
    hints = _hints(cls)
    values: dict[str, Any] = {}
    for f in fields(cls):
        if f.name == "source":
            continue
        if f.name not in data:
            if f.default is MISSING and f.default_factory is MISSING:
                ctx.fail("missing required key", f.name)
            continue
        value = _convert(hints[f.name], data[f.name], ctx.child(f.name))
        _check_bounds(f.metadata, value, ctx.child(f.name))
        values[f.name] = value
    obj = cls(**values)
    validate = getattr(obj, "_validate", None)
    if validate is not None:
        validate(ctx)
    return obj


def _check_bounds(meta: typing.Mapping[str, float], value: Any, ctx: _Context) -> None:
    if value is None or not meta:
        return
    if "gt" in meta and not value > meta["gt"]:
        ctx.fail(f"{value!r} must be > {meta['gt']:g}")
    if "ge" in meta and not value >= meta["ge"]:
        ctx.fail(f"{value!r} must be >= {meta['ge']:g}")
    if "lt" in meta and not value < meta["lt"]:
        ctx.fail(f"{value!r} must be < {meta['lt']:g}")
    if "le" in meta and not value <= meta["le"]:
        ctx.fail(f"{value!r} must be <= {meta['le']:g}")


def _type_name(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)


def _convert(hint: Any, value: Any, ctx: _Context) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], value, ctx)
    if origin is Literal:
        if not isinstance(value, str) or value not in args:
            ctx.fail(f"{value!r} is not one of {', '.join(repr(a) for a in args)}")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            ctx.fail(f"expected a list, got {_type_name(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            if not value:
                ctx.fail("must not be empty")
            return tuple(_convert(args[0], v, ctx.child(i)) for i, v in enumerate(value))
        if len(value) != len(args):
            ctx.fail(f"expected {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, ctx.child(i)) for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if is_dataclass(hint):
        return _build(hint, value, ctx)
    if hint is bool:
        if not isinstance(value, bool):
            ctx.fail(f"expected true or false, got {_type_name(value)}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            ctx.fail(f"expected a whole number, got {_type_name(value)}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            ctx.fail(f"expected a number, got {_type_name(value)}")
        if not math.isfinite(value):
            ctx.fail(f"{value!r} is not a finite number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            ctx.fail(f"expected a string, got {_type_name(value)}")
        if not value.strip():
            ctx.fail("must not be empty")
        return value
    raise TypeError(f"scenario loader cannot convert {hint!r}")  # a bug in this module, not user input
