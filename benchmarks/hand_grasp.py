"""Benchmark: the grasp lab's must-show trials and the centripetal-envelop robustness matrix.

``python -m benchmarks.hand_grasp [OUT.json] [--no-matrix]`` prints, per trial, whether it held, the
slip, the closing time, the largest contact force, the wall time and the real-time factor; then the
configuration-4 matrix (spheres 60-90 mm in 5 mm steps, 0.15-0.3 kg, 30 N pull): held with at least two
phalanges of every finger on the sphere ("ok"), and the smallest per-finger second-largest phalanx force
(the margin of the two-phalanx criterion).
"""

from __future__ import annotations

import json
import sys
import time

from workcell.lab.grasp_lab import GraspRequest, GraspResult, grasp_trial
from workcell.robot.configurations import FINGERS, PHALANGES

CASES = [
    GraspRequest(4, "sphere", (0.060,), 0.2, 30.0),
    GraspRequest(4, "sphere", (0.075,), 0.2, 30.0),
    GraspRequest(4, "sphere", (0.090,), 0.2, 30.0),
    GraspRequest(2, "cylinder", (0.070, 0.150), 0.2, 30.0),
    GraspRequest(3, "sphere", (0.030,), 0.046, 0.0),  # golf-ball mass
    GraspRequest(5, "cylinder", (0.010, 0.020), 0.003, 0.0),  # pill-like
    GraspRequest(6, "cylinder", (0.020, 0.150), 0.2, 10.0),
]
MATRIX_DIAMETERS_M = (0.060, 0.065, 0.070, 0.075, 0.080, 0.085, 0.090)
MATRIX_MASSES_KG = (0.15, 0.20, 0.25, 0.30)
MATRIX_PULL_N = 30.0


def two_phalanx_margin_n(result: GraspResult) -> float:
    """The weakest finger's second-strongest phalanx force: > 0.05 N means two phalanges touch on every finger."""
    return min(sorted(result.contacts[f][ph] for ph in PHALANGES)[-2] for f in FINGERS)


def _row(request: GraspRequest) -> dict:
    start = time.perf_counter()
    result = grasp_trial(request)
    wall = time.perf_counter() - start
    touching = result.phalanges_touching()
    return {"configuration": request.configuration, "shape": request.shape, "size_m": request.size_m,
            "mass_kg": request.mass_kg, "pull_n": request.pull_n, "held": result.held, "slip_m": result.slip_m,
            "two_phalanges_every_finger": all(len(v) >= 2 for v in touching.values()),
            "two_phalanx_margin_n": two_phalanx_margin_n(result),
            "contacts_n": {f"finger_{f}": result.contacts[f] for f in FINGERS},
            "sim_time_s": result.sim_time_s, "wall_time_s": wall, "realtime_factor": result.sim_time_s / wall,
            "max_joint_limit_violation_deg": result.max_joint_limit_violation_deg,
            "max_object_speed_m_s": result.max_object_speed_m_s,
            "closing_time_s": result.closing_time_s, "settled": result.closed_settled,
            "max_contact_force_n": result.max_contact_force_n}


def main(argv: list[str]) -> int:
    out_path = next((a for a in argv if not a.startswith("--")), None)
    rows = []
    for request in CASES:
        row = _row(request)
        rows.append(row)
        print(f"c{request.configuration} {request.shape:8s} {request.size_m}: held={row['held']!s:5s} "
              f"slip={row['slip_m'] * 1000:5.1f} mm  close {row['closing_time_s']:.2f} s "
              f"(settled={row['settled']!s:5s})  Fmax {row['max_contact_force_n']:5.1f} N  "
              f"limit+{row['max_joint_limit_violation_deg']:.2f} deg  v {row['max_object_speed_m_s']:.2f} m/s  "
              f"wall {row['wall_time_s']:.2f} s  x{row['realtime_factor']:.1f} real time", flush=True)
    matrix = []
    if "--no-matrix" not in argv:
        print(f"\nconfiguration 4, {MATRIX_PULL_N:.0f} N pull: ok = held and >= 2 phalanges on every finger "
              "(margin: weakest finger's 2nd phalanx force, N; slip mm; closing s)")
        print("  mass kg " + "".join(f"{d * 1000:>17.0f} mm" for d in MATRIX_DIAMETERS_M))
        for mass in MATRIX_MASSES_KG:
            cells = []
            for diameter in MATRIX_DIAMETERS_M:
                row = _row(GraspRequest(4, "sphere", (diameter,), mass, MATRIX_PULL_N))
                matrix.append(row)
                ok = row["held"] and row["two_phalanges_every_finger"]
                cells.append(f"{'ok ' if ok else 'BAD'} {row['two_phalanx_margin_n']:4.1f} "
                             f"{row['slip_m'] * 1000:3.1f} {row['closing_time_s']:.2f}")
            print(f"  {mass:7.2f} " + "".join(f"{c:>20s}" for c in cells), flush=True)
        passed = sum(1 for r in matrix if r["held"] and r["two_phalanges_every_finger"])
        stable = sum(1 for r in matrix if r["max_joint_limit_violation_deg"] <= 1.0 and r["max_object_speed_m_s"] <= 1.0)
        print(f"  {passed}/{len(matrix)} ok, {stable}/{len(matrix)} stable")
    if out_path:
        with open(out_path, "w") as handle:
            json.dump({"cases": rows, "c4_matrix": matrix}, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
