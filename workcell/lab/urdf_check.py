"""Validation of the robot description: check_urdf, yourdfpy, pybullet, limits, mass, kinematics.

Used by ``workcell urdf check`` and the tests. Each check is a named result, so the report says what
failed and why; exit code 0 when all pass, 1 when one fails, 2 when ``check_urdf`` is not installed.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np


class CheckResult(NamedTuple):
    name: str
    passed: bool | None  # None: could not run
    detail: str


@dataclass
class CheckReport:
    results: list[CheckResult] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        if any(r.passed is False for r in self.results):
            return 1
        if any(r.passed is None for r in self.results):
            return 2
        return 0

    def lines(self) -> list[str]:
        mark = {True: "PASS", False: "FAIL", None: "MISSING"}
        out = [f"{mark[r.passed]:7s} {r.name}: {r.detail}" for r in self.results]
        out.append({0: "all checks passed", 1: "some checks FAILED",
                    2: "check_urdf is not installed (apt-get install liburdfdom-tools); other checks passed"}
                   [self.exit_code])
        return out


def _check_urdf_tool(path: Path) -> CheckResult:
    tool = shutil.which("check_urdf")
    if tool is None:
        return CheckResult("check_urdf", None, "the check_urdf tool (liburdfdom-tools) is not on PATH")
    proc = subprocess.run([tool, str(path)], capture_output=True, text=True, timeout=60)
    ok = proc.returncode == 0 and "Successfully Parsed" in proc.stdout
    return CheckResult("check_urdf", ok, "parsed" if ok else (proc.stderr or proc.stdout).strip()[:200])


def _plausible_inertia(mass: float, inertia: np.ndarray) -> str | None:
    if not mass > 0 or mass == 1.0:
        return f"mass {mass} is missing or a placeholder"
    moments = np.linalg.eigvalsh(inertia)
    if np.any(moments <= 0):
        return "inertia is not positive definite"
    if np.allclose(np.diag(inertia), 1.0) or not np.any(np.diag(inertia)):
        return "inertia is a placeholder"
    a, b, c = sorted(moments)
    if c > a + b + 1e-12:
        return "principal moments violate the triangle inequality"
    return None


def check(urdf_path: Path, srdf_path: Path, samples: int = 100, seed: int = 0) -> CheckReport:
    import pybullet as p
    import yourdfpy

    from workcell.robot.arm import ARM_JOINT_NAMES, Robot, RobotSpec, disabled_collision_pairs

    report = CheckReport()
    report.results.append(_check_urdf_tool(urdf_path))

    model = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    report.results.append(CheckResult("yourdfpy", True, f"{len(model.robot.links)} links, "
                                      f"{len(model.robot.joints)} joints, root {model.base_link}"))
    missing = [j.name for j in model.robot.joints if j.type != "fixed" and (
        j.limit is None or j.limit.effort is None or not j.limit.effort > 0 or not j.limit.velocity
        or (j.type != "continuous" and (j.limit.lower is None or j.limit.upper is None
                                        or not j.limit.lower < j.limit.upper)))]
    report.results.append(CheckResult("joint limits", not missing,
                                      "every movable joint has position, velocity and effort limits"
                                      if not missing else f"incomplete: {', '.join(missing)}"))
    bad = []
    for link in model.robot.links:
        if link.inertial is None:
            bad.append(f"{link.name}: no inertial")
            continue
        problem = _plausible_inertia(float(link.inertial.mass), np.asarray(link.inertial.inertia))
        if problem:
            bad.append(f"{link.name}: {problem}")
    report.results.append(CheckResult("mass and inertia", not bad,
                                      f"{len(model.robot.links)} links with plausible mass properties"
                                      if not bad else "; ".join(bad)))

    client = p.connect(p.DIRECT)
    try:
        spec = RobotSpec(urdf_path=urdf_path, srdf_path=srdf_path)
        robot = Robot(client, spec=spec)
        report.results.append(CheckResult("pybullet", True, f"loaded, {len(robot.joint_infos)} joints"))
        rng = np.random.default_rng(seed)
        worst_m = worst_rad = 0.0
        for _ in range(samples):
            q = rng.uniform(robot.arm_lower, robot.arm_upper)
            robot.set_arm_q(q)
            fk = robot.world_from_link(spec.flange_link)
            dh = robot.dh_fk(q)
            worst_m = max(worst_m, float(np.linalg.norm(fk[:3, 3] - dh[:3, 3])))
            cos = np.clip((np.trace(fk[:3, :3].T @ dh[:3, :3]) - 1) / 2, -1.0, 1.0)
            worst_rad = max(worst_rad, float(np.arccos(cos)))
        ok = worst_m < 1e-3 and worst_rad < 1e-3
        report.results.append(CheckResult(
            "FK vs UR5e DH", ok, f"{samples} random configurations of {', '.join(ARM_JOINT_NAMES)}: "
            f"max position error {worst_m * 1000:.2e} mm, max rotation error {np.degrees(worst_rad):.2e} deg"))
        links = {info.linkName.decode() for info in robot.joint_infos}
        unknown = sorted({name for pair in disabled_collision_pairs(srdf_path) for name in pair} - links
                         - {"base_link"})
        report.results.append(CheckResult("SRDF", not unknown, "every disabled pair names real links"
                                          if not unknown else f"unknown links: {', '.join(unknown)}"))
    finally:
        p.disconnect(physicsClientId=client)
    return report
