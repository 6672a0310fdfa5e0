"""planning.kinematic_tree on a small synthetic tree (no simulator), and on the robot as pybullet reads it."""

from __future__ import annotations

import pytest

from planning.kinematic_tree import JOINT_FIXED, JOINT_PRISMATIC, JOINT_REVOLUTE, KinematicTree

# base -1 -> 0 (fixed) -> 1 (prismatic) -> 2 (revolute) -> 3 (fixed); 2 -> 4 (revolute); -1 -> 5 (revolute)
_INFOS = [(0, b"mast_joint", JOINT_FIXED, 0, 0, 0, 0, 0, 0, 0, 0, 0, b"mast", 0, 0, 0, -1),
          (1, "lift_joint", JOINT_PRISMATIC, 0, 0, 0, 0, 0, 0, 0, 0, 0, "carriage", 0, 0, 0, 0),
          (2, "pan_joint", JOINT_REVOLUTE, 0, 0, 0, 0, 0, 0, 0, 0, 0, "shoulder", 0, 0, 0, 1),
          (3, "tool_joint", JOINT_FIXED, 0, 0, 0, 0, 0, 0, 0, 0, 0, "tool", 0, 0, 0, 2),
          (4, "finger_joint", JOINT_REVOLUTE, 0, 0, 0, 0, 0, 0, 0, 0, 0, "finger", 0, 0, 0, 2),
          (5, "wheel_joint", JOINT_REVOLUTE, 0, 0, 0, 0, 0, 0, 0, 0, 0, "wheel", 0, 0, 0, -1)]
TREE = KinematicTree.from_joint_infos(b"base", _INFOS)


def test_names_and_parents():
    assert TREE.link_names[-1] == "base" and TREE.link_names[3] == "tool" and TREE.joint_names[1] == "lift_joint"
    assert TREE.links == (-1, 0, 1, 2, 3, 4, 5)
    assert TREE.parent_of(3) == 2 and TREE.parent_of(0) == -1
    with pytest.raises(ValueError):
        TREE.parent_of(-1)
    assert TREE.path_to_base(3) == (3, 2, 1, 0) and TREE.path_to_base(-1) == ()


def test_descent_subtree_roots_and_fixed_links():
    assert TREE.descends_from(3, 2) and TREE.descends_from(2, 2) and not TREE.descends_from(5, 2)
    assert all(TREE.descends_from(link, -1) for link in TREE.links)
    assert TREE.subtree(2) == {2, 3, 4} and TREE.subtree(5) == {5}
    assert TREE.root(3, {1, 2}) == 2 and TREE.root(0, {1, 2}) == -1 and TREE.root(1, {1, 2}) == 1
    assert TREE.links_fixed_to_base() == (-1, 0)
    assert TREE.carrier(3, {"shoulder", "base"}) == "shoulder"  # up the fixed tool joint
    with pytest.raises(ValueError):
        TREE.carrier(4, {"shoulder"})  # the finger's joint moves: not merged into the shoulder


def test_the_robots_tree_is_the_one_its_hand_and_checker_use(client):
    from workcell.robot.arm import Robot

    robot = Robot(client)
    tree = robot.tree
    assert tree.link_names[-1] == "base_link"
    assert robot.hand.link_indices == tree.subtree(robot.link_index("palm"))
    assert robot.link_index("tcp") in robot.hand.link_indices
    fixed = robot.links_fixed_to_base()
    assert fixed[0] == -1 and robot.link_index("lift_mast") in fixed and robot.link_index("lift_carriage") not in fixed
