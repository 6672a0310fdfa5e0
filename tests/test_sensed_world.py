"""The sensed world model (workcell/skills/sensed_world.py) on real scenes: the robot cut out of its own
frames, the map against the true wood, and a whole episode planned against the map."""

from __future__ import annotations

import json

import numpy as np
import pybullet as p
import pytest

from perception.camera import back_project, transform
from perception.capture import capture
from tests.helpers.cli import REPO, run_cli
from workcell.episode.lifecycle import Episode

SMALL = REPO / "tests" / "data" / "apple_small.toml"


@pytest.fixture(scope="module")
def sensed_episode():
    episode = Episode(str(SMALL), 3, world_model="sensed")
    episode.reset()
    yield episode
    episode.close()


def _robot_boxes(episode, grow_m: float) -> list[tuple[np.ndarray, np.ndarray]]:
    robot = episode.robot
    n = p.getNumJoints(robot.body_id, physicsClientId=episode.client)
    out = []
    for link in range(-1, n):
        lo, hi = p.getAABB(robot.body_id, link, physicsClientId=episode.client)
        out.append((np.asarray(lo) - grow_m, np.asarray(hi) + grow_m))
    return out


def _inside_any(points: np.ndarray, boxes) -> np.ndarray:
    inside = np.zeros(len(points), dtype=bool)
    for lo, hi in boxes:
        inside |= np.all((points >= lo) & (points <= hi), axis=1)
    return inside


@pytest.mark.slow
def test_the_wrist_camera_sees_its_fingers_and_the_self_filter_takes_them_out(sensed_episode):
    episode = sensed_episode
    pose = episode.robot.world_from_link(episode.robot.spec.wrist_camera_link)
    frame = capture(episode.client, episode.wrist_camera, pose, episode.renderer)
    mask = episode.world_model.robot_pixels(frame, episode.wrist_camera)
    rows, cols = np.nonzero(np.isfinite(frame.depth_m))
    points = transform(frame.world_from_camera, back_project(frame.depth_m, frame.intrinsic_cv, rows, cols))
    on_robot = _inside_any(points, _robot_boxes(episode, -0.005))  # surely the robot: inside a link's box
    assert on_robot.sum() > 200  # the trip: the fingers are in view, a map without the filter gets them
    assert mask[rows, cols][on_robot].mean() > 0.97
    off_robot = ~_inside_any(points, _robot_boxes(episode, 0.05))
    # the world stays in the map but for the band round the robot's outline the filter gives up
    assert mask[rows, cols][off_robot].mean() < 0.06


@pytest.mark.slow
def test_the_map_holds_no_robot_and_its_hard_voxels_are_wood(sensed_episode):
    """After the first survey: no occupied voxel inside the robot's links, and the voxels it calls
    neither foliage nor fruit lie on the true wood (the referee's geometry, read by the test)."""
    from perception.occupancy import OTHER

    model = sensed_episode.world_model
    occupied = model.map.occupied()
    centres = model.map.centres_m(np.nonzero(occupied))
    candidates = centres[_inside_any(centres, _robot_boxes(sensed_episode, 0.03))]
    client, robot = sensed_episode.client, sensed_episode.robot.body_id
    ball = p.createCollisionShape(p.GEOM_SPHERE, radius=0.005, physicsClientId=client)
    in_robot = [c for c in candidates if p.getClosestPoints(robot, -1, 0.0, collisionShapeB=ball,
                                                            collisionShapePositionB=c.tolist(), physicsClientId=client)]
    assert len(candidates) > 0 and not in_robot
    hard = model.map.centres_m(np.nonzero(occupied & (model.map.majority_class() == OTHER)))
    assert len(hard) > 20
    a, b, r = (np.concatenate(parts) for parts in zip(*(t.geometry.arrays() for t in sensed_episode.scene.trees),
                                                       strict=True))
    d = b - a
    t = np.clip(np.einsum("pnk,nk->pn", hard[:, None, :] - a[None], d) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
    gap = (np.linalg.norm(hard[:, None, :] - (a[None] + t[..., None] * d[None]), axis=-1) - r[None]).min(axis=1)
    assert np.mean(gap < model.map.settings.voxel_m) > 0.95


@pytest.mark.slow
def test_a_sensed_episode_picks_and_says_which_world_it_planned_in(tmp_path):
    out = tmp_path / "sensed.json"
    proc = run_cli("run", str(SMALL), "--seed", "1", "--world-model", "sensed", "--json", str(out), timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (episode,) = json.loads(out.read_text())["episodes"]
    assert episode["world_model"] == "sensed"
    picked = [f for f in episode["fruits"] if f["outcome"] == "picked"]
    assert len(picked) >= 3, [(f["id"], f["outcome"], f["failures"]) for f in episode["fruits"]]


@pytest.mark.slow
def test_wood_no_camera_saw_is_hit_felt_marked_and_recorded():
    """A branch put across the arm's way after the survey: the map does not hold it, the planner plans
    through it, the arm feels it (its joint torques, or the wrist where the hand meets it: then the map
    holds it now), stops and backs off, and the referee records a wood collision."""
    from workcell.robot.grasp_poses import TcpPose

    with Episode(str(SMALL), 3, world_model="sensed") as episode:
        mover = episode.mover
        from workcell.skills.motion import command

        ready = np.asarray(episode.robot.spec.keyframes["ready"], dtype=float)
        ready[0] = 0.6  # the arm at the lift height where the way in front of the hand is empty in the map
        episode.robot.set_arm_q(ready)
        command(episode.robot, ready, np.zeros_like(ready))
        episode.skills.settle(0.3)
        start = episode.robot.tcp_pose()
        model = episode.world_model
        def occupied_near(point: np.ndarray, radius_m: float) -> int:
            return int(np.sum(model.map.state_at(model.map.centres_m(model.map.ball_indices(point, radius_m))) == 2))

        goal_position = start.position_m + np.array([0.35, 0.0, 0.0])
        middle = 0.5 * (start.position_m + goal_position) + np.array([0.04, 0.0, 0.0])
        branch = episode.scene.add_hidden_branch(middle + [0.0, -0.3, 0.0], middle + [0.0, 0.3, 0.0], 0.02)
        assert occupied_near(middle, 0.03) == 0  # no camera saw it
        marked_before = occupied_near(middle, 0.06)
        checker = mover.checker()
        try:
            goal = mover.ik(checker, TcpPose(goal_position, np.asarray(start.quaternion_xyzw)), [mover.current_q()])
            assert goal.ok, goal.reason
            move = mover.plan_to(checker, goal.q)
        finally:
            checker.close()
        assert not move.ok and move.contact, move.reason
        episode.skills.settle(0.2)
        touching = [c for c in p.getContactPoints(episode.robot.body_id, branch, physicsClientId=episode.client)
                    if c[8] < 0.0]
        assert not touching  # backed off: nothing presses on the branch any more
        if "wrist" in move.reason:  # the hand felt it: the pad marks the map there
            assert occupied_near(middle, 0.06) > marked_before
        else:  # the arm met it first: its joint torques felt it, and do not say where along the arm
            assert "beyond the arm model" in move.reason, move.reason
        result = episode.result()
    hits = [c for c in result.collisions if c["kind"] == "wood" and c["body"] == "hidden branch"]
    assert hits and hits[0]["peak_force_n"] > 15.0, result.collisions
    assert branch is not None


@pytest.mark.slow
def test_a_sensed_episode_gives_the_same_json_for_the_same_seed(tmp_path):
    from workcell.referee.metrics import without_wall_clock

    docs = []
    for name in ("first", "again"):
        out = tmp_path / f"{name}.json"
        proc = run_cli("run", str(SMALL), "--seed", "2", "--world-model", "sensed", "--json", str(out), timeout=900)
        assert proc.returncode == 0, proc.stderr[-3000:]
        docs.append(without_wall_clock(json.loads(out.read_text())))
    assert docs[0] == docs[1]


@pytest.mark.slow
@pytest.mark.parametrize("space", ["unknown", "leaves"])
def test_unknown_canopy_space_and_leaves_keep_the_arm_out_and_let_the_hand_in(sensed_episode, space):
    """The "hand-only" policy's keep-out boxes meet the arm behind the wrist (for leaves: its long links)
    and never the hand: a box of them around the whole robot is met by those links only (and by some:
    the trip)."""
    from planning.checker_model import GROUP_KEEP_OUT, GROUP_LEAVES_KEEP_OUT
    from workcell.skills.sensed_world import ARM_LINKS, LEAVES_KEEP_OUT_LINKS, UNSEEN

    model = sensed_episode.world_model
    lo, hi = model.unseen_cells() if space == "unknown" else model.leaf_boxes()
    assert len(lo) > 100  # after the survey, most of the canopy's inside is unknown, and its face leaves
    group, links_of_group = ((GROUP_KEEP_OUT, ARM_LINKS) if space == "unknown"
                             else (GROUP_LEAVES_KEEP_OUT, LEAVES_KEEP_OUT_LINKS))
    world = model.planning_world()
    mover = sensed_episode.mover
    q = mover.current_q()
    checker = mover.checker()
    try:
        assert not [c for c in checker.contacts(q) if c[1] == UNSEEN]  # the arm starts out of the canopy
    finally:
        checker.close()
    tcp = sensed_episode.robot.tcp_pose().position_m
    world._unseen_bodies += world._add_boxes((tcp - 2.0)[None], (tcp + 2.0)[None], UNSEEN, keep_out=group)
    checker = mover.checker()
    try:
        links = {link for link, other in checker.contacts(q) if other == UNSEEN}
    finally:
        checker.close()
        world._unseen = world._unseen_at = None  # rebuilt without the test's box at the next check
    assert links and links <= links_of_group, links


@pytest.mark.slow
def test_space_the_arm_has_been_in_is_no_longer_unknown(sensed_episode):
    model = sensed_episode.world_model
    poses = model._self_filter.world_from_links(model._body_links)
    inside = np.concatenate([pts @ T[:3, :3].T + T[:3, 3] for T, pts in zip(poses, model._body_points, strict=True)])
    model._body_q = None
    model.body_moved()
    assert len(inside) > 1000 and not np.any(model.map.state_at(inside) == 0)


@pytest.mark.slow
def test_a_contact_at_the_robots_own_bins_marks_nothing_and_one_in_the_canopy_marks_wood(sensed_episode):
    """What the hand meets in a rack bin (a fruit it put there) is not wood: a mark there reached the
    carriage and put every later plan's start in collision. The trip: the same contact in the canopy."""
    from workcell.world.bins import RackBin

    model = sensed_episode.world_model
    m = model.map
    saved = (m.log_odds.copy(), m.observed.copy(), m.hits.copy(), m.version)
    try:
        rack = [b for b in sensed_episode.scene.bins if isinstance(b, RackBin)]
        assert rack
        for b in rack:
            model.mark_contact(b.position_m + np.array([0.0, 0.0, 0.04]))
        assert m.version == saved[3]
        section = sensed_episode.scenario.episode.working_section
        centre = 0.5 * (np.asarray(section.min_m) + np.asarray(section.max_m))
        model.mark_contact(centre)
        assert m.version == saved[3] + 1 and m.state_at(centre[None])[0] == 2
    finally:
        m.log_odds[:], m.observed[:], m.hits[:] = saved[:3]
        m.version = saved[3]


@pytest.mark.slow
def test_a_close_look_plans_round_its_fruit_on_the_fine_map_which_keeps_the_wood_it_saw():
    """Round the fruit nearest the wood, looked at from 0.22 m: the fine map's obstacles take under half
    the room of the coarse map's in its box, yet hold every true wood point the look saw (but on the fruit
    the fingers wrap); a fine map made after the look, from the journal, is the one made before it."""
    from perception.camera import look_at
    from workcell.skills.sensed_world import FRUIT_CARVE_MARGIN_M
    from workcell.world.orchard import segment_point_distance

    with Episode(str(SMALL), 3, world_model="sensed") as episode:
        episode.reset()
        model = episode.world_model
        a, b, r = (np.concatenate(parts) for parts in zip(*(t.geometry.arrays() for t in episode.scene.trees),
                                                           strict=True))

        def wood_gap(points: np.ndarray) -> np.ndarray:
            return np.array([np.min(segment_point_distance(a, b, q)[0] - r) for q in points])

        tracks = [t for t in model.fruit if not t.gone]
        target = min(tracks, key=lambda t: wood_gap(t.centre_m[None])[0] - t.radius_m)
        model.focus(target.centre_m)
        assert model.fine is not None and model.fine.settings.voxel_m == pytest.approx(0.01)
        frame = capture(episode.client, episode.wrist_camera,
                        look_at(target.centre_m + np.array([-0.22, 0.0, 0.0]), target.centre_m), episode.renderer)
        model.integrate(frame, episode.wrist_camera, [])
        fine, live = model.fine_blocked(), model.fine.log_odds.copy()
        coarse_m3 = model.blocked()[model._fine_in_coarse()].sum() * model.map.settings.voxel_m ** 3
        assert fine.sum() * model.fine.settings.voxel_m ** 3 < 0.5 * coarse_m3

        rows, cols = np.nonzero(np.isfinite(frame.depth_m))
        points = transform(frame.world_from_camera, back_project(frame.depth_m, frame.intrinsic_cv, rows, cols))
        f = model.fine
        points = points[np.all((points >= f.min_m) & (points < f.max_m), axis=1)][::5]
        on_fruit = np.array([min(np.linalg.norm(q - t.centre_m) - t.radius_m for t in tracks)
                             for q in points]) < FRUIT_CARVE_MARGIN_M
        wood = points[(wood_gap(points) < 0.003) & ~on_fruit]
        assert len(wood) > 50  # the trip: the look sees the spur
        idx = np.floor((wood - f.min_m) / f.settings.voxel_m).astype(int)
        assert fine[idx[:, 0], idx[:, 1], idx[:, 2]].all()

        model._fine_at = None
        model.focus(target.centre_m)  # replayed from the journal, the look included
        assert np.array_equal(model.fine.log_odds, live)


@pytest.mark.slow
def test_a_hand_left_pressed_on_wood_pulls_free_the_way_the_load_pushes():
    """Backing off along its path can leave the hand pressed on what it met (apple seed 2: every later
    move felt the jump and stopped). The wrist's load says which way is out; the trip: the load is there."""
    from workcell.skills.motion import command
    from workcell.skills.mover import PINNED_N

    with Episode(str(SMALL), 3, world_model="sensed") as episode:
        ready = np.asarray(episode.robot.spec.keyframes["ready"], dtype=float)
        ready[0] = 0.6
        episode.robot.set_arm_q(ready)
        command(episode.robot, ready, np.zeros_like(ready))
        episode.skills.settle(0.3)
        palm = episode.robot.link_pose("palm").position_m
        axis = episode.robot.tcp_pose().position_m - palm
        side = np.cross(axis, [0.0, 0.0, 1.0])
        side /= np.linalg.norm(side)
        middle = palm + np.array([0.0, 0.0, 0.05])
        branch = episode.scene.add_hidden_branch(middle + 0.3 * side, middle - 0.3 * side, 0.02)
        episode.skills.settle(0.3)

        def pressing() -> list:
            return [c for c in p.getContactPoints(episode.robot.body_id, branch, physicsClientId=episode.client)
                    if c[8] < 0.0]

        assert np.linalg.norm(episode.robot.hand.external_force_n()) > PINNED_N and pressing()
        checker = episode.mover.checker()
        try:
            episode.mover.pull_free(checker)
        finally:
            checker.close()
        episode.skills.settle(0.2)
        assert np.linalg.norm(episode.robot.hand.external_force_n()) < PINNED_N and not pressing()


@pytest.mark.slow
def test_a_retry_from_the_pre_grasp_it_never_left_does_not_move():
    """A failed approach that never started leaves the hand at the pre-grasp; the retry's way back is then
    no move, even where a contact mark now covers the hand (the new look or a felt contact put it in the
    map's clearance). The trip: a pre-grasp 3 cm away is a straight move through that mark, and fails."""
    from types import SimpleNamespace

    from workcell.robot.grasp_poses import TcpPose
    from workcell.skills.reach import back_to_pre_grasp

    with Episode(str(SMALL), 3, world_model="sensed") as episode:
        episode.reset()
        here = episode.robot.tcp_pose()
        episode.world_model.mark_contact(here.position_m)
        percept = SimpleNamespace(measurement=SimpleNamespace(diameter_m=0.07))

        def target(offset_m: np.ndarray):
            pre = TcpPose(here.position_m + offset_m, here.quaternion_xyzw)
            return SimpleNamespace(approach=SimpleNamespace(pre_grasp=pre), percept=percept,
                                   centre_m=here.position_m + offset_m + np.array([0.0, 0.0, 0.3]))

        stayed = back_to_pre_grasp(episode.skills, target(np.zeros(3)))
        assert stayed.ok and np.linalg.norm(episode.robot.tcp_pose().position_m - here.position_m) < 0.005
        moved = back_to_pre_grasp(episode.skills, target(np.array([0.0, 0.03, 0.0])))
        assert not moved.ok


@pytest.mark.slow
def test_the_hand_keeps_out_of_unknown_space_far_from_the_fruit_it_reaches_for(sensed_episode):
    """Once the robot focuses on a fruit, unknown canopy cells farther than ``HAND_UNSEEN_M`` from it and
    from where the hand set out are met by the hand too (the hand put in one touches it); the cells near
    it keep the arm out only (the hand put in one touches nothing: the trip)."""
    from workcell.skills.sensed_world import ARM_LINKS, HAND_UNSEEN_M, UNSEEN

    model = sensed_episode.world_model
    saved = model.hand_zone_m
    world = model.planning_world()
    twin = world.twin_id
    base = p.getBasePositionAndOrientation(twin, physicsClientId=world.client)
    mover = sensed_episode.mover
    q = mover.current_q()

    def volume_m3(lo, hi) -> float:
        return float(np.prod(hi - lo, axis=1).sum())

    def hand_meets_unseen_at(point_m: np.ndarray) -> bool:
        checker = mover.checker()
        try:
            with checker.session():
                tcp = np.asarray(checker.tcp_pose(q)[0])
            p.resetBasePositionAndOrientation(twin, (np.asarray(base[0]) + point_m - tcp).tolist(), base[1],
                                              physicsClientId=world.client)
            return any(link not in ARM_LINKS and other == UNSEEN for link, other in checker.contacts(q))
        finally:
            p.resetBasePositionAndOrientation(twin, *base, physicsClientId=world.client)
            checker.close()

    try:
        everything = model.unseen_cells()
        target = next(t for t in model.fruit if not t.gone)
        model.focus(target.centre_m)
        world.refresh()
        far, near = model.unseen_cells(hand=True), model.unseen_cells()
        assert len(far[0]) and len(near[0])
        assert volume_m3(*far) + volume_m3(*near) == pytest.approx(volume_m3(*everything))
        for point in model.hand_zone_m:
            gap_m = np.linalg.norm(np.maximum(0.0, np.maximum(far[0] - point, point - far[1])), axis=1)
            assert gap_m.min() > HAND_UNSEEN_M
        biggest = int(np.argmax(np.prod(far[1] - far[0], axis=1)))
        assert hand_meets_unseen_at(0.5 * (far[0][biggest] + far[1][biggest]))
        centre = target.centre_m
        assert np.linalg.norm(np.maximum(0.0, np.maximum(near[0] - centre, centre - near[1])), axis=1).min() < 0.05
        assert not hand_meets_unseen_at(centre)
    finally:
        model.hand_zone_m = saved
        world._unseen = world._unseen_at = None


@pytest.mark.slow
def test_a_reach_for_an_open_line_never_moves_to_a_line_found_blocked():
    """The retry after a line the look blocked asks ``to_pre_grasp`` for open lines only: handed the
    approach whose line the first reach found blocked, it tries only other postures whose line is open
    (none of its tries is the blocked one). The trip: without ``open_only`` the blocked line is tried."""
    from workcell.skills.motion import command
    from workcell.skills.mover import candidate_approaches
    from workcell.skills.reach import TRAVEL_CONFIGURATION, approach_is_open, target_allowance, to_pre_grasp

    for seed in (3, 1, 2, 4, 5):  # the first seed whose first fruit has an open line and a blocked one
        episode = Episode(str(SMALL), seed, world_model="sensed")
        episode.reset()
        target = episode.next_target()
        if target is not None:
            m = target.percept.measurement
            centre = np.asarray(m.centre_world_m, dtype=float)
            episode.world_model.focus(centre)
            fruit_body = episode.world_model.target_body_at(centre)
            configuration = target.ranking.configurations[0]
            approaches = candidate_approaches(centre, m.diameter_m / 2, m.free_directions)
            for k in range(min(len(approaches), 6)):  # each of the first directions tried first in turn
                q_from = episode.mover.current_q()
                move, lines = to_pre_grasp(episode.skills, target, approaches[k:] + approaches[:k], [configuration],
                                           fruit_body)
                if move is not None and move.ok and lines:
                    break
            if move is not None and move.ok and lines:
                break
        episode.close()
    else:
        pytest.fail("no first fruit of seeds 1-5 has an open line and a blocked one")
    try:
        blocked_a = lines[0][0]
        allowance = target_allowance(fruit_body, centre, m.diameter_m / 2)

        def line_open(a, q) -> bool:  # in the map as it is now, checked as to_pre_grasp checks it
            checker = episode.mover.checker(allowed=episode.world_model.fruit_touching_robot())
            checker.set_hand_q(episode.hand.preshape_q(TRAVEL_CONFIGURATION))
            try:
                return approach_is_open(episode.skills, checker, q, configuration, centre, m.diameter_m, a, allowance)
            finally:
                checker.close()

        def from_where_it_was_found(**kw):  # the arm back where the blocked line was found from
            episode.robot.set_arm_q(q_from)
            command(episode.robot, q_from, np.zeros_like(q_from))
            episode.skills.settle(0.2)
            return to_pre_grasp(episode.skills, target, [blocked_a], [configuration], fruit_body, **kw)[1]

        assert all(line_open(a, q) for a, q in from_where_it_was_found(open_only=True))
        assert not all(line_open(a, q) for a, q in from_where_it_was_found())
    finally:
        episode.close()


@pytest.mark.slow
@pytest.mark.parametrize("way_out", [True, False])
def test_a_place_with_no_plan_from_the_pull_goes_out_the_way_it_came_and_plans_again(way_out):
    """Where no plan to the bin starts from the end of the pull (the planner's budget ran out, as among
    branches it does), the hand goes PLACE_RETREAT_M out along its approach and plans from there. The
    trip: without a way out it plans only from where it is."""
    from planning.results import PlanFailure
    from workcell.skills.grasp import PLACE_RETREAT_M, place
    from workcell.skills.mover import MoveResult

    with Episode(str(SMALL), 3, world_model="sensed") as episode:  # the arm at its clear start posture
        mover = episode.mover
        start = episode.robot.tcp_pose().position_m
        out = np.array([0.0, 0.0, -1.0])  # the way that is free from there
        planned_from = []

        def plan_to(checker, goal_q, escape=True, guard=True):
            planned_from.append(episode.robot.tcp_pose().position_m)
            return MoveResult(False, "plan:timeout: the test's", failure=PlanFailure.TIMEOUT)

        mover.plan_to = plan_to
        grade = episode.scenario.grading.grades[0].label
        moved = place(episode.skills, grade, None, np.array([0.0, 0.0, 0.05]), 0.035,
                      out_world=out if way_out else None)
        assert not moved.ok and planned_from
        here = planned_from[:-1] if way_out else planned_from
        assert all(np.linalg.norm(q - start) < 0.005 for q in here)
        if way_out:
            assert np.linalg.norm(planned_from[-1] - (start + PLACE_RETREAT_M * out)) < 0.01
