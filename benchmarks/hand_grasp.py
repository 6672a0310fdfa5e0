"""Benchmark: wall time and real-time factor of grasp-lab trials (``python -m benchmarks.hand_grasp``)."""

from __future__ import annotations

import json
import sys
import time

from workcell.grasp_lab import GraspRequest, grasp_trial

CASES = [
    GraspRequest(4, "sphere", (0.060,), 0.2, 30.0),
    GraspRequest(4, "sphere", (0.075,), 0.2, 30.0),
    GraspRequest(4, "sphere", (0.090,), 0.2, 30.0),
    GraspRequest(2, "cylinder", (0.070, 0.150), 0.2, 30.0),
    GraspRequest(3, "sphere", (0.030,), 0.046, 0.0),  # golf-ball mass
    GraspRequest(5, "cylinder", (0.010, 0.020), 0.003, 0.0),  # pill-like
    GraspRequest(6, "cylinder", (0.020, 0.150), 0.2, 10.0),
]


def main() -> int:
    rows = []
    for request in CASES:
        start = time.perf_counter()
        result = grasp_trial(request)
        wall = time.perf_counter() - start
        rows.append({"configuration": request.configuration, "shape": request.shape, "size_m": request.size_m,
                     "held": result.held, "slip_m": result.slip_m, "sim_time_s": result.sim_time_s,
                     "wall_time_s": wall, "realtime_factor": result.sim_time_s / wall,
                     "max_joint_limit_violation_deg": result.max_joint_limit_violation_deg,
                     "closing_time_s": result.closing_time_s, "settled": result.closed_settled,
                     "max_contact_force_n": result.max_contact_force_n})
        print(f"c{request.configuration} {request.shape:8s} {request.size_m}: held={result.held!s:5s} "
              f"slip={result.slip_m * 1000:7.1f} mm  close {result.closing_time_s:.2f} s "
              f"(settled={result.closed_settled!s:5s})  Fmax {result.max_contact_force_n:5.1f} N  sim {result.sim_time_s:.2f} s  wall {wall:.2f} s  "
              f"x{result.sim_time_s / wall:.1f} real time")
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as handle:
            json.dump(rows, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
