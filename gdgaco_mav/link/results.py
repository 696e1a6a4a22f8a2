"""Mission transfer results: MAV_MISSION_RESULT plus the outcomes only the client can observe.

Values 0-15 are MAV_MISSION_RESULT exactly as the autopilot sends them in MISSION_ACK.type;
the client-side outcomes (timeout, read-back mismatch, ...) live at 1000+ so they can never be
confused with a value received on the wire.
"""

from __future__ import annotations

import enum


class MissionResult(enum.IntEnum):
    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15
    # --- client-side outcomes (never on the wire) ---
    TIMEOUT = 1000  #: the peer stopped answering (retries exhausted)
    VERIFY_MISMATCH = 1001  #: the read-back differs from what was uploaded
    CONNECTION_ERROR = 1002  #: the transport failed (socket closed, serial gone)
    CANCELLED = 1003  #: cancelled by us (we sent MISSION_ACK OPERATION_CANCELLED)

    @classmethod
    def from_wire(cls, value: int) -> "MissionResult":
        """MISSION_ACK.type → member; unknown values map to ERROR."""
        try:
            member = cls(int(value))
        except ValueError:
            return cls.ERROR
        return member if member.is_wire else cls.ERROR

    @property
    def is_wire(self) -> bool:
        """True for MAV_MISSION_RESULT values (received from / sent to the autopilot)."""
        return self.value < 1000

    @property
    def mav_name(self) -> str:
        """``MAV_MISSION_INVALID_SEQUENCE`` for wire values, ``TIMEOUT`` for client-side ones."""
        return f"MAV_MISSION_{self.name}" if self.is_wire else self.name

    @property
    def ok(self) -> bool:
        return self is MissionResult.ACCEPTED
