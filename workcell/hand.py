"""The underactuated three-finger hand (placeholder while the actuation model is written)."""

from __future__ import annotations

from collections.abc import Mapping


class Hand:
    def __init__(self, client: int, body_id: int, joint_index_by_name: Mapping[str, int], sim=None) -> None:
        self.client = client
        self.body_id = body_id
        self.joint_index_by_name = dict(joint_index_by_name)
