"""A loaded body's kinematic tree, by pybullet index, as plain data: the one place the link tree is walked.

pybullet numbers a body's links like its joints: link ``i`` is the child of joint ``i``, and the base is
link -1. A :class:`KinematicTree` holds, per link, its name, its parent joint's name and type, and its
parent link, and answers the questions the robot, the hand and the planning checker ask of the tree
(which links lie beyond the palm, which are rigidly fixed to the base, which arm joint a link moves with,
which link a merged-away link was folded into). It is pure Python: the one reader from a simulator,
:func:`planning.pybullet_checker.kinematic_tree_of`, builds it with :meth:`KinematicTree.from_joint_infos`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

BASE = -1
"""The base link's index."""

# pybullet's joint type numbers (``pybullet.JOINT_REVOLUTE`` ...), so the tree needs no simulator
JOINT_REVOLUTE = 0
JOINT_PRISMATIC = 1
JOINT_FIXED = 4


@dataclass(frozen=True)
class KinematicTree:
    """Names, parents and joint types of one body's links (index -1: the base, which has no joint)."""

    link_names: Mapping[int, str]
    """Link index -> link name, the base (-1) included."""
    joint_names: Mapping[int, str]
    """Joint index (= its child link's index) -> joint name."""
    parents: Mapping[int, int]
    """Link index -> its parent link's index (-1: the base)."""
    joint_types: Mapping[int, int]
    """Joint index -> pybullet joint type (:data:`JOINT_FIXED` ...)."""

    @classmethod
    def from_joint_infos(cls, base_link_name: str, joint_infos: Iterable[Sequence[Any]]) -> KinematicTree:
        """From ``pybullet.getJointInfo`` records (raw tuples or named ones: index 0 the joint index, 1 its
        name, 2 its type, 12 the child link's name, 16 the parent link's index; names bytes or str)."""
        links, joints, parents, types = {BASE: _text(base_link_name)}, {}, {}, {}
        for info in joint_infos:
            j = int(info[0])
            joints[j] = _text(info[1])
            types[j] = int(info[2])
            links[j] = _text(info[12])
            parents[j] = int(info[16])
        return cls(MappingProxyType(links), MappingProxyType(joints), MappingProxyType(parents),
                   MappingProxyType(types))

    @property
    def links(self) -> tuple[int, ...]:
        """Every link index, the base (-1) first."""
        return tuple(self.link_names)

    def parent_of(self, link: int) -> int:
        """The parent link's index (-1: the base). The base has none."""
        if link == BASE:
            raise ValueError("the base link has no parent")
        return self.parents[link]

    def path_to_base(self, link: int) -> tuple[int, ...]:
        """``link``, its parent, its parent's parent ... up to the base's child (the base itself excluded)."""
        path = []
        while link != BASE:
            path.append(link)
            link = self.parents[link]
        return tuple(path)

    def descends_from(self, link: int, ancestor: int) -> bool:
        """Whether ``link`` is ``ancestor`` or lies beyond it (every link descends from the base, -1)."""
        return ancestor == BASE or ancestor in self.path_to_base(link)

    def subtree(self, ancestor: int) -> frozenset[int]:
        """``ancestor`` and every link beyond it."""
        return frozenset(link for link in self.link_names if self.descends_from(link, ancestor))

    def root(self, link: int, joints: Collection[int]) -> int:
        """The nearest link at or above ``link`` that is the child of one of ``joints`` (-1: the base).

        With the arm joints: links with the same root never move relative to each other."""
        for at in self.path_to_base(link):
            if at in joints:
                return at
        return BASE

    def fixed_to_base(self, link: int) -> bool:
        """Whether only fixed joints lie between ``link`` and the base (the base itself included)."""
        return all(self.joint_types[at] == JOINT_FIXED for at in self.path_to_base(link))

    def links_fixed_to_base(self) -> tuple[int, ...]:
        """Link indices rigidly attached to the base (the base, -1, first): on a fixed base they never move."""
        return tuple(link for link in self.link_names if self.fixed_to_base(link))

    def carrier(self, link: int, names: Collection[str]) -> str:
        """The name of the nearest link at or above ``link`` whose name is in ``names``, going up fixed
        joints only (where ``URDF_MERGE_FIXED_LINKS`` puts a link)."""
        while self.link_names[link] not in names and link != BASE and self.joint_types[link] == JOINT_FIXED:
            link = self.parents[link]
        if self.link_names[link] not in names:
            raise ValueError(f"link {self.link_names[link]!r} is not in the twin")
        return self.link_names[link]


def _text(name: str | bytes) -> str:
    return name.decode() if isinstance(name, bytes) else str(name)
