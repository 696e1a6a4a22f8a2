"""A whole mission: the items as they go on the wire, plus what the files carry beside them.

``items`` are in upload order with ``seq`` = index. ArduPilot missions carry the home position
as item 0 (a placeholder the autopilot replaces with its real home) and the route from seq 1;
PX4 missions carry no home item. The home position is kept separately in any case, because the
files need it (QGC ``plannedHomePosition``, WPL line 0) and the relative altitude frame is
relative to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from gdgaco_mav.mission.items import MissionItem

Autopilot = Literal["ardupilot", "px4"]

#: MAV_AUTOPILOT values
MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12

AUTOPILOT_IDS: dict[str, int] = {"ardupilot": MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": MAV_AUTOPILOT_PX4}


@dataclass(frozen=True, slots=True, kw_only=True)
class Mission:
    items: tuple[MissionItem, ...]
    autopilot: Autopilot
    vehicle_type: int  #: MAV_TYPE
    home_lat_deg: float
    home_lon_deg: float
    home_alt_amsl_m: float
    cruise_speed_m_s: float = 0.0
    hover_speed_m_s: float = 0.0

    def __post_init__(self) -> None:
        if self.autopilot not in AUTOPILOT_IDS:
            raise ValueError(f"autopilot: expected 'ardupilot' or 'px4', got {self.autopilot!r}")
        for i, item in enumerate(self.items):
            if item.seq != i:
                raise ValueError(f"item {i}: seq is {item.seq}, expected {i}")
        for name in ("home_lat_deg", "home_lon_deg", "home_alt_amsl_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name}: must be finite")

    @property
    def has_home_item(self) -> bool:
        """True when item 0 is the home position (ArduPilot convention)."""
        return self.autopilot == "ardupilot"

    @property
    def route_items(self) -> tuple[MissionItem, ...]:
        """The items after the home placeholder (all items for PX4)."""
        return self.items[1:] if self.has_home_item else self.items

    @property
    def autopilot_id(self) -> int:
        return AUTOPILOT_IDS[self.autopilot]
