"""The grasp lab's must-show cases (issue 2), run through real pybullet physics.

Each trial runs once (cached per request) and several tests read its result.
"""

from __future__ import annotations

import functools
import subprocess
import sys

import pytest

from workcell.lab.grasp_lab import GraspRequest, GraspResult, grasp_trial

GOLF_BALL_KG = 0.046  # a golf ball: 42.7 mm, 45.9 g (the 30 mm sphere of the issue at a golf ball's mass)
PILL_KG = 0.003  # a 10 x 20 mm pill/coin-like cylinder of ~1.9 g/cm3 weighs ~3 g

ENVELOP = {
    "c4-sphere-60": GraspRequest(4, "sphere", (0.060,), mass_kg=0.2, pull_n=30.0),
    "c4-sphere-75": GraspRequest(4, "sphere", (0.075,), mass_kg=0.2, pull_n=30.0),
    "c4-sphere-90": GraspRequest(4, "sphere", (0.090,), mass_kg=0.2, pull_n=30.0),
    "c2-cylinder-70x150": GraspRequest(2, "cylinder", (0.070, 0.150), mass_kg=0.2, pull_n=30.0),
}
PINCH_3 = GraspRequest(3, "sphere", (0.030,), mass_kg=GOLF_BALL_KG)
PINCH_5 = GraspRequest(5, "cylinder", (0.010, 0.020), mass_kg=PILL_KG)
PULL_6 = GraspRequest(6, "cylinder", (0.020, 0.150), mass_kg=0.2, pull_n=10.0)
EVERY_CASE = {**ENVELOP, "c3-sphere-30": PINCH_3, "c5-cylinder-10x20": PINCH_5, "c6-bar-20": PULL_6}


@functools.cache
def trial(request: GraspRequest) -> GraspResult:
    return grasp_trial(request)


@pytest.mark.parametrize("case", list(ENVELOP))
def test_envelop_holds_against_30_n_pull_with_two_phalanges_on_every_finger(case):
    result = trial(ENVELOP[case])
    assert result.held, result.to_json()
    assert result.slip_m < 0.01
    touching = result.phalanges_touching()
    assert all(len(v) >= 2 for v in touching.values()), touching


@pytest.mark.parametrize("case", list(EVERY_CASE))
def test_no_joint_beyond_its_limit_and_nothing_launched(case):
    result = trial(EVERY_CASE[case])
    assert result.max_joint_limit_violation_deg <= 1.0, result.max_joint_limit_violation_deg
    assert result.max_object_speed_m_s <= 1.0, result.max_object_speed_m_s


def test_pinch_3_holds_a_golf_ball_sized_sphere_with_distal_phalanges_only():
    result = trial(PINCH_3)
    assert result.held, result.to_json()
    touching = result.phalanges_touching()
    assert all(phalanges == ["distal"] for phalanges in touching.values()), touching


def test_pinch_5_holds_a_pill_with_distal_phalanges_only():
    result = trial(PINCH_5)
    assert result.held, result.to_json()
    touching = result.phalanges_touching()
    assert touching[1] == ["distal"] and touching[3] == ["distal"] and touching[2] == [], touching
    assert result.slip_m < 0.005


def test_pinch_linkage_keeps_the_distal_pads_parallel_to_the_approach():
    """Middle locked straight, distal bent back by the proximal's angle: the pads face each other, so the
    squeeze does not push the pill toward the palm (straight fingers lean in ~21 deg for 10 mm)."""
    result = trial(PINCH_5)
    for finger in (1, 3):
        q1, q2, q3 = result.finger_q_rad[finger]
        assert q1 > 0.3, q1  # the proximal closed well past the ~21 deg a straight finger needs
        assert q3 < -0.3, q3  # the distal bent back below straight
        assert abs(q1 + q2 + q3) < 0.05, (q1, q2, q3)  # tip pad within 3 deg of the approach axis


def test_pull_hooks_a_20_mm_bar_against_10_n():
    result = trial(PULL_6)
    assert result.held, result.to_json()
    assert result.slip_m < 0.01
    assert result.palm_contact_n < 1.0  # hooked by the fingers, not pressed against the palm
    assert sum(1 for v in result.phalanges_touching().values() if v) == 3


def test_close_settles_fast_and_gently_on_an_apple_sized_sphere():
    """The episode's cycle budget needs close() back in well under a second; the default grip must not
    bruise (per-phalanx force well under 15 N with the fruit just hanging in the hand)."""
    result = trial(GraspRequest(4, "sphere", (0.075,), mass_kg=0.2, pull_n=0.0))
    assert result.held
    assert result.closed_settled
    assert result.closing_time_s < 0.7, result.closing_time_s
    assert result.max_contact_force_n < 15.0, result.max_contact_force_n  # measured ~12 N, closing impact included


def test_preshape_reaches_every_track_position():
    import pybullet as p

    from workcell.core.sim import Simulation
    from workcell.robot.arm import Robot

    client = p.connect(p.DIRECT)
    try:
        sim = Simulation(client)
        robot = Robot(client)
        for configuration in range(1, 7):
            assert robot.hand.preshape(configuration, sim), configuration
    finally:
        p.disconnect(physicsClientId=client)


@pytest.mark.parametrize("argv", [
    ["--configuration", "7", "--object", "sphere", "--size", "0.07"],
    ["--configuration", "4", "--object", "sphere", "--size", "-1"],
    ["--configuration", "4", "--object", "pyramid", "--size", "0.07"],
    ["--configuration", "4", "--object", "sphere", "--size", "nan"],
    ["--configuration", "4", "--object", "sphere", "--size", "0.07", "--mass", "-0.2"],
    ["--configuration", "4", "--object", "box", "--size", "0.07"],
    ["--configuration", "4", "--object", "sphere", "--size", "2.0"],
])
def test_bad_input_is_one_line_and_exit_2(argv, tmp_path):
    out = tmp_path / "g.json"
    proc = subprocess.run([sys.executable, "-m", "workcell.cli", "grasp", *argv, "--json", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("pybullet build time")]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_grasp_command_writes_json(tmp_path):
    import json

    out = tmp_path / "g.json"
    proc = subprocess.run([sys.executable, "-m", "workcell.cli", "grasp", "--configuration", "4", "--object",
                           "sphere", "--size", "0.075", "--pull", "30", "--json", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    for key in ("held", "contacts", "max_contact_force_n", "slip_m"):
        assert key in doc
    assert doc["held"] is True
    assert set(doc["contacts"]) == {"finger_1", "finger_2", "finger_3"}


# The sizes between the must-show ones and the mass range of apples and oranges (0.15-0.3 kg): the cage
# must not depend on the diameter falling on a lucky contact order (python -m benchmarks.hand_grasp runs
# the whole 7 x 4 matrix).
@pytest.mark.parametrize("diameter_m", [0.065, 0.070, 0.080, 0.085])
@pytest.mark.parametrize("mass_kg", [0.15, 0.30])
def test_envelop_between_the_must_show_sizes_and_over_the_fruit_mass_range(diameter_m, mass_kg):
    result = trial(GraspRequest(4, "sphere", (diameter_m,), mass_kg=mass_kg, pull_n=30.0))
    assert result.held, result.to_json()
    assert result.slip_m < 0.01
    assert all(len(v) >= 2 for v in result.phalanges_touching().values()), result.phalanges_touching()
    assert result.stable


def test_a_fruit_wedged_in_the_open_hand_is_let_go_in_a_wider_open_shape():
    """The release shape splays the proximal phalanges out (envelop) and differs from the grasp's."""
    import pybullet as p

    from workcell.robot.arm import Robot
    from workcell.robot.configurations import CONFIGURATIONS, ENVELOP, release_configuration

    client = p.connect(p.DIRECT)
    try:
        robot = Robot(client)
        hand = robot.hand
        for number in CONFIGURATIONS:
            wider = release_configuration(number)
            assert wider != number and CONFIGURATIONS[wider].mode == ENVELOP, (number, wider)
            proximal = [robot.joint_index(f"finger_{f}_joint_1") for f in (1, 2, 3)]
            assert all(hand.preshape_q(wider)[j] <= hand.preshape_q(number)[j] for j in proximal), (number, wider)
        assert release_configuration(3) == 4  # the centripetal pinch opens to the centripetal envelop
    finally:
        p.disconnect(physicsClientId=client)
