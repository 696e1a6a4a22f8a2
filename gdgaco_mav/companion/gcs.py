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
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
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
