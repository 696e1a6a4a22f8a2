"""The one place pymavlink is imported: MAVLink 2 always, one dialect for the whole package.

pymavlink speaks MAVLink 1 until it sees a MAVLink 2 packet unless ``MAVLINK20=1`` is set
*before* ``pymavlink.mavutil`` is first imported. Every module of gdgaco-mav (and the fake
autopilot in ``sitl_tests``) gets ``mavutil`` and the dialect module from here::

    from gdgaco_mav.link.mavlink import mavutil, mavlink

``mavlink`` is the generated dialect module (``ardupilotmega``, a superset of ``common``):
message classes (``mavlink.MAVLink_mission_item_int_message``), constants
(``mavlink.MAV_MISSION_ACCEPTED``) and the ``mavlink.MAVLink`` encoder/decoder class.
"""

from __future__ import annotations

import os

# Must happen before the first import of pymavlink.mavutil anywhere in the process.
os.environ["MAVLINK20"] = "1"
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil  # noqa: E402

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # pragma: no cover - imported too early elsewhere
    # someone imported mavutil before us without MAVLINK20: switch the dialect to v2 now
    mavutil.set_dialect(os.environ["MAVLINK_DIALECT"])

mavlink = mavutil.mavlink

__all__ = ["mavutil", "mavlink", "new_codec"]


def new_codec(system_id: int, component_id: int, file: object = None) -> "mavlink.MAVLink":
    """A MAVLink 2 encoder/decoder with our identity (for in-memory transports and tests).

    ``codec.parse_buffer(data)`` decodes bytes; ``msg.pack(codec)`` encodes one message.
    """
    codec = mavlink.MAVLink(file, srcSystem=system_id, srcComponent=component_id)
    codec.robust_parsing = True
    return codec
