"""What the ground station hears: STATUSTEXT for the events an operator must know.

:class:`GcsNotifier` listens to the :class:`~gdgaco_mav.companion.events.EventLog` and turns the
few events that need a person (a re-plan uploaded and why, a safe action, a refusal or HOLD, a
failed upload, the daemon starting and stopping) into STATUSTEXT of at most 50 bytes, prefixed
``CC:`` (companion computer) so the operator can tell them from the autopilot's. Rate-limited:
at most one text per ``min_interval_s`` (QGroundControl and Mission Planner show every one, and
a radio link of a few kB/s must not be flooded); what arrives faster waits in a short queue
(the oldest low-severity text is dropped when it overflows) and goes out on :meth:`pump`.

Everything else stays in the event record. The texts themselves are sent by the caller's
``send(message)`` (the link), built by :func:`gdgaco_mav.link.telemetry.statustext_message`.

:class:`MissionChangeWatcher` is the other side: what a ground station on another link can see
of a mission that someone else (this daemon) replaced, from the autopilot's own stream. On real
ArduCopter 4.7 SITL (``tests/data/ardupilot-copter-gcs-view*.tlog``, docs/service.md) that is:
PARAM_VALUE ``MIS_TOTAL`` and MISSION_CURRENT ``total`` when the item count changes,
"Auto mission changed, restarted command" (or "... but failed to restart command") while it
flies the mission in AUTO, and the daemon's own ``CC: Mission ...`` text, which ArduPilot
forwards to every link. MISSION_CURRENT ``mission_id`` (MAVLink's plan id, not in pymavlink
2.4.50's dialect: read from the raw payload) is watched too; ArduPilot sends none (payload of
at most 6 bytes), PX4 does.
"""

from __future__ import annotations

import logging
import struct
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.telemetry import statustext_message

log = logging.getLogger(__name__)

PREFIX = "CC: "

SEV_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
SEV_WARNING = mavlink.MAV_SEVERITY_WARNING
SEV_NOTICE = mavlink.MAV_SEVERITY_NOTICE
SEV_INFO = mavlink.MAV_SEVERITY_INFO


def text_for(rec: dict) -> tuple[str, int] | None:
    """The STATUSTEXT (without prefix) and severity an event deserves, or None."""
    e = rec.get("event")
    if e == "replan":
        return f"Replan up: {rec.get('reason', '')}", SEV_NOTICE
    if e == "upload":
        if rec.get("dry_run"):
            return None
        if rec.get("result") != "ok":
            return f"Upload failed: {rec.get('result', '')}", SEV_WARNING
        if rec.get("reason") == "initial":
            return f"Mission up: {rec.get('items')} items, reload plan", SEV_INFO
        if rec.get("reason") in ("replan", "retry", "resume"):
            return f"Mission replaced ({rec.get('items')} it): reload", SEV_NOTICE
        return None
    if e == "action" and "result" in rec:  # the command sent (the decision itself has no result)
        return f"{rec.get('action', '?')}: {rec.get('reason', '')}", SEV_CRITICAL
    if e == "hold":
        return f"Refused: {rec.get('reason', '')}", SEV_WARNING
    if e == "threat" and rec.get("action") not in (None, "", "none", "log"):
        return f"Traffic {rec.get('track')}: {rec.get('action')}", SEV_WARNING
    if e == "error":
        return f"Error: {rec.get('what', '')}", SEV_WARNING
    if e == "done":
        return f"Stopped: {rec.get('reason', '')}", SEV_INFO
    if e == "start":
        return "Companion planner started" + (" (dry run)" if rec.get("dry_run") else ""), SEV_INFO
    return None


class GcsNotifier:
    """Event listener → rate-limited STATUSTEXT through ``send``; ``clock`` in seconds."""

    def __init__(self, send: Callable[[Any], None], *, clock: Callable[[], float], min_interval_s: float = 1.0,
                 queue_len: int = 6, enabled: bool = True) -> None:
        self.send = send
        self.clock = clock
        self.min_interval_s = min_interval_s
        self.enabled = enabled
        self._queue: deque[tuple[str, int]] = deque()
        self._queue_len = queue_len
        self._last_s = -float("inf")
        self.sent: list[str] = []  #: texts sent (for the record and tests)
        self.dropped = 0

    def __call__(self, rec: dict) -> None:
        if not self.enabled:
            return
        found = text_for(rec)
        if found is None:
            return
        text, sev = found
        self._queue.append((PREFIX + text, sev))
        while len(self._queue) > self._queue_len:
            worst = max(range(len(self._queue)), key=lambda i: (self._queue[i][1], -i))  # least severe, oldest
            del self._queue[worst]
            self.dropped += 1
        self.pump()

    def pump(self) -> None:
        """Send the next queued text when the rate limit allows (call it every tick)."""
        if not self._queue or self.clock() - self._last_s < self.min_interval_s:
            return
        text, sev = self._queue.popleft()
        msg = statustext_message(text, sev)
        try:
            self.send(msg)
        except Exception as exc:  # the link may be down: the event record still has it
            log.warning("STATUSTEXT not sent (%s): %s", exc, text)
            return
        self._last_s = self.clock()
        self.sent.append(msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "ignore"))


#: STATUSTEXT beginnings that say the mission changed: ArduCopter/Rover in AUTO (ModeAuto's
#: mission change check), and this daemon's own upload texts (``text_for``)
AUTOPILOT_CHANGE_TEXTS = ("Auto mission changed",)
COMPANION_CHANGE_TEXTS = (PREFIX + "Mission replaced", PREFIX + "Mission up")


def mission_current_ids(msg: Any) -> tuple[int, int, int]:
    """MISSION_CURRENT's (mission_id, fence_id, rally_points_id) from the received payload.

    MAVLink 2 extension fields (mavlink/mavlink#2012) after seq, total, mission_state and
    mission_mode; pymavlink 2.4.50's ardupilotmega dialect does not decode them, so they are read
    from the frame (trailing zero bytes are truncated on the wire: a short payload means 0, i.e.
    "not supported")."""
    buf = bytes(msg.get_msgbuf()) if hasattr(msg, "get_msgbuf") else b""
    if len(buf) < 10 or buf[0] != 0xFD:  # MAVLink 1 frame or none: no extensions
        return 0, 0, 0
    payload = buf[10:10 + buf[1]].ljust(18, b"\x00")
    return struct.unpack_from("<III", payload, 6)


@dataclass(frozen=True, slots=True)
class MissionChangeSignal:
    """One sign that the vehicle's mission changed: ``kind`` is ``total`` (MISSION_CURRENT),
    ``mis_total`` (PARAM_VALUE), ``mission_id``, ``autopilot_text`` or ``companion_text``."""

    t_s: float
    kind: str
    detail: str


class MissionChangeWatcher:
    """Feed it what a ground-station link receives (``update(now_s, msg)``); it collects the
    signals that the vehicle's mission changed since the station last read it.

    Values seen first are the baseline (no signal); ``mark_read()`` after a download makes the
    current values the baseline again. Only messages from ``system_id`` count (None: any)."""

    def __init__(self, *, system_id: int | None = 1) -> None:
        self.system_id = system_id
        self.signals: list[MissionChangeSignal] = []
        self._total: int | None = None
        self._mis_total: int | None = None
        self._mission_id: int | None = None
        self._read_index = 0

    def update(self, now_s: float, msg: Any) -> MissionChangeSignal | None:
        if msg is None or (self.system_id is not None and msg.get_srcSystem() != self.system_id):
            return None
        kind = msg.get_type()
        found: MissionChangeSignal | None = None
        if kind == "MISSION_CURRENT":
            if self._total is not None and msg.total != self._total:
                found = MissionChangeSignal(now_s, "total", f"{self._total} -> {msg.total}")
            self._total = msg.total
            mid = mission_current_ids(msg)[0]
            if mid and self._mission_id is not None and mid != self._mission_id:
                found = MissionChangeSignal(now_s, "mission_id", f"{self._mission_id:#x} -> {mid:#x}")
            self._mission_id = mid or self._mission_id
        elif kind == "PARAM_VALUE":
            name = msg.param_id.decode() if isinstance(msg.param_id, bytes) else msg.param_id
            if name.rstrip("\x00") == "MIS_TOTAL":
                value = int(round(msg.param_value))
                if self._mis_total is not None and value != self._mis_total:
                    found = MissionChangeSignal(now_s, "mis_total", f"{self._mis_total} -> {value}")
                self._mis_total = value
        elif kind == "STATUSTEXT":
            text = msg.text.decode("utf-8", "ignore") if isinstance(msg.text, bytes) else msg.text
            if text.startswith(AUTOPILOT_CHANGE_TEXTS):
                found = MissionChangeSignal(now_s, "autopilot_text", text)
            elif text.startswith(COMPANION_CHANGE_TEXTS):
                found = MissionChangeSignal(now_s, "companion_text", text)
        if found is not None:
            self.signals.append(found)
        return found

    @property
    def changed(self) -> bool:
        """Whether a signal came since the last ``mark_read()``."""
        return len(self.signals) > self._read_index

    def pending(self) -> list[MissionChangeSignal]:
        return self.signals[self._read_index:]

    def mark_read(self) -> None:
        """The station has just read the mission: what came so far is accounted for."""
        self._read_index = len(self.signals)
