"""Compare a read-back mission with what was uploaded, allowing the autopilots' known rewrites.

ArduPilot (observed on 4.7.0-dev SITL, ``../shared/captures``):
* item 0 comes back as the real home, frame 0 (GLOBAL, AMSL), whatever was uploaded there;
* the ``_INT`` frames come back as their float twins: 5 → 0, 6 → 3, 11 → 10;
* ``current`` is run-time state, not content;
* a NaN param ("use the default", e.g. the yaw of a waypoint) may come back as 0.0: AP_Mission
  stores only the params a command uses (a copter waypoint keeps its hold time, not its yaw).
PX4: no home item; frames come back as sent; ``current`` marks the active item.
Both: values travel as float32 (params, z), so they are compared after float32 rounding, NaN
equal to NaN.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

from gdgaco_mav.mission.items import MissionItem

#: MISSION_ITEM_INT frames ArduPilot reports as their float twin on read-back
ARDUPILOT_FRAME_REWRITES = {5: 0, 6: 3, 11: 10}


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0] if math.isfinite(v) else v


def _same_f32(a: float, b: float) -> bool:
    fa, fb = _f32(a), _f32(b)
    return (math.isnan(fa) and math.isnan(fb)) or fa == fb


def _norm_frame(frame: int, autopilot: str) -> int:
    return ARDUPILOT_FRAME_REWRITES.get(frame, frame) if autopilot == "ardupilot" else frame


def readback_differences(sent: Sequence[MissionItem], got: Sequence[MissionItem], *,
                         autopilot: str = "ardupilot", home_item: bool | None = None,
                         max_reported: int = 5) -> list[str]:
    """Human-readable differences (empty when the read-back matches).

    ``home_item`` (default: ArduPilot) skips item 0, which the vehicle replaces by its home.
    """
    diffs: list[str] = []
    if len(sent) != len(got):
        diffs.append(f"uploaded {len(sent)} items, read back {len(got)}")
        return diffs
    if home_item is None:
        home_item = autopilot == "ardupilot"
    first = 1 if home_item and sent and sent[0].seq == 0 else 0
    for a, b in zip(sent[first:], got[first:]):
        where = f"item {a.seq}"
        if b.seq != a.seq:
            diffs.append(f"{where}: read back as seq {b.seq}")
        if _norm_frame(a.frame, autopilot) != _norm_frame(b.frame, autopilot):
            diffs.append(f"{where}: frame {a.frame} read back as {b.frame}")
        if a.command != b.command:
            diffs.append(f"{where}: command {a.command} read back as {b.command}")
        if a.autocontinue != b.autocontinue:
            diffs.append(f"{where}: autocontinue {a.autocontinue} read back as {b.autocontinue}")
        if a.x != b.x or a.y != b.y:
            diffs.append(f"{where}: x/y {a.x},{a.y} read back as {b.x},{b.y}")
        for name in ("param1", "param2", "param3", "param4", "z"):
            va, vb = getattr(a, name), getattr(b, name)
            if autopilot == "ardupilot" and name != "z" and math.isnan(va) and vb == 0.0:
                continue  # not stored by AP_Mission: read back as 0
            if not _same_f32(va, vb):
                diffs.append(f"{where}: {name} {va!r} read back as {vb!r}")
        if a.mission_type != b.mission_type:
            diffs.append(f"{where}: mission_type {a.mission_type} read back as {b.mission_type}")
        if len(diffs) >= max_reported:
            break
    return diffs[:max_reported]
