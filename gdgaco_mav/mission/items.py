"""One mission item as MAVLink's MISSION_ITEM_INT carries it: the unit every mission layer shares.

Global-frame positions are integers in degE7 (``x`` = latitude, ``y`` = longitude), exactly as
MISSION_ITEM_INT sends them, so a file → item → wire → item → file round trip loses nothing.
``z`` is the altitude in metres in the item's ``frame``. Unused params are ``0.0`` or NaN as
the command's definition says; two items are equal when all fields are equal, NaN equal to NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

# MAV_FRAME values used here (common.xml)
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11

# MAV_CMD values used here
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178

#: MAV_MISSION_TYPE_MISSION
MAV_MISSION_TYPE_MISSION = 0


def deg_to_e7(value_deg: float) -> int:
    """Degrees → degE7 integer, rounded to nearest (1e-7° ≈ 1.1 cm)."""
    return int(round(value_deg * 1e7))


def e7_to_deg(value_e7: int) -> float:
    return value_e7 / 1e7


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MissionItem:
    """A MISSION_ITEM_INT's content (target ids excluded)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0  #: latitude, degE7 (global frames) or local x
    y: int = 0  #: longitude, degE7 (global frames) or local y
    z: float = 0.0  #: altitude, metres in ``frame``
    mission_type: int = MAV_MISSION_TYPE_MISSION

    def __post_init__(self) -> None:
        if self.seq < 0:
            raise ValueError(f"seq must be >= 0, got {self.seq}")
        if not isinstance(self.x, int) or not isinstance(self.y, int):
            raise TypeError("x and y are degE7 integers")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    def __hash__(self) -> int:
        return hash((self.seq, self.frame, self.command, self.x, self.y))

    @property
    def lat_deg(self) -> float:
        return e7_to_deg(self.x)

    @property
    def lon_deg(self) -> float:
        return e7_to_deg(self.y)

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)
