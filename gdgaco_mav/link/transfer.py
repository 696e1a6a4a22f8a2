"""The mission protocol client as an explicit state machine, with no I/O inside.

The caller owns the clock and the transport. It starts one operation, feeds every incoming
message and the time, and sends whatever the machine returns::

    client = MissionTransferClient(own_system=1, own_component=191, target_system=1)
    out = client.start_upload(now_s, items)         # -> [MISSION_COUNT]
    while not client.finished:
        for msg in out: transport.send(msg)
        msg = transport.recv(timeout=client.deadline_s - now_s)
        out = client.on_message(now, msg) if msg else client.on_tick(now)
    client.raise_for_result()                       # MissionTransferError(result=...) on failure

Operations (one at a time; :meth:`start_*` on a busy client raises ``RuntimeError``):

* upload: MISSION_COUNT → answer each MISSION_REQUEST_INT *and* MISSION_REQUEST (ArduPilot asks
  with the deprecated one even on MAVLink 2) with MISSION_ITEM_INT → MISSION_ACK.
* partial write: MISSION_WRITE_PARTIAL_LIST(start, end) → the same item exchange for that range.
* download: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT k → MISSION_ITEM_INT k
  → ... → our MISSION_ACK(ACCEPTED).
* clear: MISSION_CLEAR_ALL → MISSION_ACK.  set current: MISSION_SET_CURRENT → MISSION_CURRENT.

Timing (MAVLink mission protocol defaults, configurable): ``timeout_s`` (1.5 s) waiting for the
answer to a command (COUNT, REQUEST_LIST, CLEAR_ALL, SET_CURRENT), ``item_timeout_s`` (0.25 s)
between items. On a timeout the last message is sent again; ``retries`` consecutive timeouts
at the same sequence number end the transfer with ``TIMEOUT``; the count resets whenever the
sequence advances. Only progress restarts that timer: a re-request from the autopilot is
answered, but the timer runs on, so a peer that asks for the same item forever times out like
a silent one. On top of that every operation has a total deadline, :attr:`give_up_s`, fixed
when it starts (uploads) or when the count arrives (downloads) and never moved by the peer:
the patience for the command plus the patience for each item, ``(retries + 1) ×
(timeout_s + n × item_timeout_s)``. Past it the operation ends with ``TIMEOUT``.

Robustness rules (see ``docs/link.md``):

* Only messages from the target system/component and addressed to us (or broadcast) and of
  the operation's mission type are looked at; everything else is ignored, so traffic for another
  ground station is never consumed.
* MISSION_ACK(INVALID_SEQUENCE) during an upload is not fatal (ArduPilot sends it for a
  duplicate/out-of-order item and carries on).
* Stale messages from an earlier transfer are never taken for this one: an ACCEPTED ack before
  every item was requested, a request beyond the next sequence, an item or count that was not
  asked for are ignored.
* When our final item is re-sent because the ack was lost and ArduPilot answers MISSION_ACK
  (ERROR) ("no upload in progress"), the upload had completed: the result is ACCEPTED with
  ``outcome.ack_lost = True``, and callers should verify by read-back.
* Items are validated before anything is sent (:func:`validate_items`), and every item a
  download receives is validated the same way: a vehicle that sends an item our own upload
  would refuse (latitude 200°, frame 200, a NaN latitude) ends the download with
  ``MAV_MISSION_INVALID`` naming the item, so bad data never reaches a mission file.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from gdgaco_mav.errors import MissionTransferError, MissionValidationError
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.mission.items import MAV_MISSION_TYPE_MISSION, MissionItem

log = logging.getLogger(__name__)

#: MISSION_COUNT.count is a uint16
MAX_ITEMS = 65535

#: Frames whose x/y are latitude/longitude (degE7 in MISSION_ITEM_INT)
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
#: Frames that are valid in a mission at all (MAV_FRAME enum, deprecated local ones included)
KNOWN_FRAMES = frozenset(v for k, v in vars(mavlink).items()
                         if k.startswith("MAV_FRAME_") and isinstance(v, int) and k != "MAV_FRAME_ENUM_END")
KNOWN_COMMANDS = frozenset(v for k, v in vars(mavlink).items()
                           if k.startswith("MAV_CMD_") and isinstance(v, int) and k != "MAV_CMD_ENUM_END")


class Operation(enum.Enum):
    UPLOAD = "upload"
    PARTIAL_WRITE = "partial write"
    DOWNLOAD = "download"
    CLEAR = "clear"
    SET_CURRENT = "set current"


class Step(enum.Enum):
    IDLE = "idle"
    WAIT_FIRST_REQUEST = "wait first request"  # upload/partial: COUNT/PARTIAL sent
    SEND_ITEMS = "send items"  # upload/partial: answering requests, waiting for next or ACK
    WAIT_COUNT = "wait count"  # download: REQUEST_LIST sent
    REQUEST_ITEMS = "request items"  # download
    WAIT_ACK = "wait ack"  # clear
    WAIT_CURRENT = "wait current"  # set current
    DONE = "done"


@dataclass(frozen=True, slots=True, kw_only=True)
class TransferOutcome:
    """How an operation ended."""

    operation: Operation
    result: MissionResult
    items: tuple[MissionItem, ...] = ()  #: download: the items received, in seq order
    ack_lost: bool = False  #: upload accepted but the final ACK never arrived (verify it!)
    detail: str = ""
    resends: int = 0  #: messages we sent again after a timeout or a re-request

    @property
    def ok(self) -> bool:
        return self.result is MissionResult.ACCEPTED


@dataclass(frozen=True, slots=True, kw_only=True)
class Progress:
    operation: Operation
    done: int  #: items transferred so far
    total: int  #: items in the transfer (0 while unknown)


def validate_items(items: Sequence[MissionItem], *, mission_type: int = MAV_MISSION_TYPE_MISSION,
                   first_seq: int = 0, source: str = "") -> None:
    """Check items before any of them is sent; raise :class:`MissionValidationError` naming one.

    Sequence numbers contiguous from ``first_seq``, one mission type, a known frame and command,
    latitude/longitude in range for global frames, finite altitude, no infinite params (NaN is
    allowed: many commands use it for "unchanged"), byte-sized flags. ``source`` (a file name)
    starts every message, so a user knows which file holds the item.
    """
    prefix = f"{source}: " if source else ""
    if len(items) > MAX_ITEMS:
        raise MissionValidationError(f"{prefix}mission: {len(items)} items, at most {MAX_ITEMS} fit in MISSION_COUNT")
    for i, it in enumerate(items):
        where = f"{prefix}mission item {first_seq + i}"
        if it.seq != first_seq + i:
            raise MissionValidationError(f"{where}: seq is {it.seq}, expected {first_seq + i}")
        if it.mission_type != mission_type:
            raise MissionValidationError(f"{where}: mission_type {it.mission_type}, expected {mission_type}")
        if it.frame not in KNOWN_FRAMES:
            raise MissionValidationError(f"{where}: unknown frame {it.frame}")
        if it.command not in KNOWN_COMMANDS:
            raise MissionValidationError(f"{where}: unknown command {it.command}")
        if not (0 <= it.current <= 255 and 0 <= it.autocontinue <= 255):
            raise MissionValidationError(f"{where}: current/autocontinue must be 0..255")
        if not (-2**31 <= it.x < 2**31 and -2**31 <= it.y < 2**31):
            raise MissionValidationError(f"{where}: x/y do not fit in int32")
        for n, p in enumerate(it.params, start=1):
            if math.isinf(p):
                raise MissionValidationError(f"{where}: param{n} is infinite")
        if not math.isfinite(it.z):
            raise MissionValidationError(f"{where}: z (altitude) must be finite, got {it.z}")
        if it.frame in GLOBAL_FRAMES and not (it.x == 0 and it.y == 0):
            if not -900_000_000 <= it.x <= 900_000_000:
                raise MissionValidationError(f"{where}: latitude {it.x / 1e7} out of range [-90, 90]")
            if not -1_800_000_000 <= it.y <= 1_800_000_000:
                raise MissionValidationError(f"{where}: longitude {it.y / 1e7} out of range [-180, 180]")


def item_to_msg(item: MissionItem, target_system: int, target_component: int) -> Any:
    """MissionItem → MISSION_ITEM_INT message."""
    return mavlink.MAVLink_mission_item_int_message(
        target_system, target_component, item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        item.x, item.y, item.z, item.mission_type)


def item_from_msg(msg: Any) -> MissionItem:
    """MISSION_ITEM_INT (or the float MISSION_ITEM, converted to degE7 in global frames) → item."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        if not (math.isfinite(x) and math.isfinite(y) and abs(x) < 2**31 and abs(y) < 2**31):
            raise MissionValidationError(f"mission item {msg.seq}: x/y {x}, {y} are not finite int32-sized numbers")
        if msg.frame in GLOBAL_FRAMES:
            x, y = int(round(x * 1e7)), int(round(y * 1e7))
        else:
            x, y = int(round(x)), int(round(y))
    return MissionItem(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
                       current=int(msg.current), autocontinue=int(msg.autocontinue),
                       param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
                       param4=float(msg.param4), x=int(x), y=int(y), z=float(msg.z),
                       mission_type=int(getattr(msg, "mission_type", 0)))


class MissionTransferClient:
    """One mission-protocol operation at a time, driven by ``on_message``/``on_tick``.

    Every public method takes ``now_s`` (any monotonic clock, seconds) and returns the list of
    pymavlink messages to send, in order. Nothing here reads a clock, sleeps or touches a socket.
    """

    def __init__(self, *, own_system: int, own_component: int, target_system: int,
                 target_component: int = 1, timeout_s: float = 1.5, item_timeout_s: float = 0.25,
                 retries: int = 5, adaptive_timeout: bool = False, min_item_timeout_s: float = 0.02) -> None:
        if timeout_s <= 0 or item_timeout_s <= 0 or retries < 0 or min_item_timeout_s <= 0:
            raise ValueError("timeouts must be > 0 and retries >= 0")
        self.own_system = own_system
        self.own_component = own_component
        self.target_system = target_system
        self.target_component = target_component
        self.timeout_s = timeout_s
        self.item_timeout_s = item_timeout_s
        self.retries = retries
        self.adaptive_timeout = adaptive_timeout
        self.min_item_timeout_s = min_item_timeout_s
        self._srtt: float | None = None  # smoothed item round-trip time (RFC 6298), kept across transfers
        self._rttvar = 0.0
        self._reset()
        self.outcome: TransferOutcome | None = None

    @classmethod
    def from_params(cls, params: Any) -> "MissionTransferClient":
        """Build from :class:`gdgaco_mav.config.LinkParams`."""
        return cls(own_system=params.system_id, own_component=params.component_id,
                   target_system=params.target_system, target_component=params.target_component,
                   timeout_s=params.transfer_timeout_s, item_timeout_s=params.item_timeout_s,
                   retries=params.retries,
                   adaptive_timeout=getattr(params, "adaptive_item_timeout", False),
                   min_item_timeout_s=getattr(params, "min_item_timeout_s", 0.02))

    # --- state ------------------------------------------------------------------------
    def _reset(self) -> None:
        self.step = Step.IDLE
        self.operation: Operation | None = None
        self.mission_type = MAV_MISSION_TYPE_MISSION
        self._items: tuple[MissionItem, ...] = ()
        self._first = 0  # first seq of the transfer (partial write: start_index)
        self._last = -1  # last seq of the transfer
        self._highest = -1  # upload: newest seq sent (requested, or inferred after INVALID_SEQUENCE)
        self._received: list[MissionItem] = []
        self._count = 0
        self._tries = 0  # consecutive timeouts at the current sequence
        self._progress_s = 0.0  # when the sequence last advanced (or the operation started)
        self._resent = False  # upload: the window was re-sent since the last progress or push
        self._requested = -1  # upload: highest seq the vehicle asked for (it holds all before)
        self._resends = 0
        self._copies = 0  # upload: times item _highest was sent; download: times the request was sent
        self._sent_at: float | None = None  # first send of the newest item/request (RTT sample)
        self._last_item_seq = -1  # seq of the last item we sent
        self._ignored_error: MissionResult | None = None  # an ERROR ack taken for stale
        self._last_sent: Any = None
        self._current_target = -1
        self.deadline_s = math.inf  #: when :meth:`on_tick` must next run (timer, never past give_up_s)
        self.give_up_s = math.inf  #: the operation's total deadline (see the module docstring)

    @property
    def busy(self) -> bool:
        return self.step not in (Step.IDLE, Step.DONE)

    @property
    def finished(self) -> bool:
        return self.step is Step.DONE

    @property
    def result(self) -> MissionResult | None:
        return self.outcome.result if self.outcome else None

    @property
    def progress(self) -> Progress:
        op = self.operation or Operation.UPLOAD
        if op in (Operation.UPLOAD, Operation.PARTIAL_WRITE):
            total = self._last - self._first + 1
            done = max(0, self._requested - self._first) + (1 if self.finished and self.outcome and self.outcome.ok else 0)
            return Progress(operation=op, done=min(done, total), total=total)
        if op is Operation.DOWNLOAD:
            return Progress(operation=op, done=len(self._received), total=self._count)
        return Progress(operation=op, done=1 if self.finished else 0, total=1)

    def raise_for_result(self) -> TransferOutcome:
        """Return the outcome if it is ACCEPTED; raise :class:`MissionTransferError` otherwise."""
        if self.outcome is None:
            raise RuntimeError("no operation has finished")
        if not self.outcome.ok:
            o = self.outcome
            text = f"mission {o.operation.value} failed: {o.result.mav_name}"
            raise MissionTransferError(f"{text} ({o.detail})" if o.detail else text, result=o.result)
        return self.outcome

    # --- starting operations ------------------------------------------------------------
    def _begin(self, op: Operation, now_s: float, mission_type: int) -> None:
        if self.busy:
            raise RuntimeError(f"a mission {self.operation.value} is in progress")  # type: ignore[union-attr]
        self._reset()
        self.outcome = None
        self.operation = op
        self.mission_type = mission_type
        self._started_s = now_s
        self._progress_s = now_s
        self.give_up_s = now_s + self._patience(0)

    def _patience(self, n_items: int) -> float:
        """The total time an operation of ``n_items`` items may take: what the fixed timeouts and
        retries allow for the command and for each item, once (a peer cannot earn more)."""
        return (self.retries + 1) * (self.timeout_s + n_items * self.item_timeout_s)

    def start_upload(self, now_s: float, items: Sequence[MissionItem], *,
                     mission_type: int = MAV_MISSION_TYPE_MISSION) -> list[Any]:
        """Validate ``items`` (seq 0..n-1), then send MISSION_COUNT.

        An empty list is sent as MISSION_COUNT(0), which clears the mission on both autopilots.
        """
        items = tuple(items)
        validate_items(items, mission_type=mission_type)
        self._begin(Operation.UPLOAD, now_s, mission_type)
        self._items = items
        self._first, self._last = 0, len(items) - 1
        self._count = len(items)
        self.give_up_s = now_s + self._patience(len(items))
        self.step = Step.WAIT_FIRST_REQUEST
        msg = mavlink.MAVLink_mission_count_message(self.target_system, self.target_component,
                                                    len(items), mission_type)
        return self._send(now_s, msg, self._command_wait())

    def start_partial_write(self, now_s: float, items: Sequence[MissionItem], *,
                            mission_type: int = MAV_MISSION_TYPE_MISSION) -> list[Any]:
        """Replace items ``items[0].seq .. items[-1].seq`` of the vehicle's mission in place."""
        items = tuple(items)
        if not items:
            raise MissionValidationError("partial write: no items given")
        validate_items(items, mission_type=mission_type, first_seq=items[0].seq)
        self._begin(Operation.PARTIAL_WRITE, now_s, mission_type)
        self._items = items
        self._first, self._last = items[0].seq, items[-1].seq
        self.give_up_s = now_s + self._patience(len(items))
        self._highest = self._first - 1
        self._requested = self._first - 1
        self.step = Step.WAIT_FIRST_REQUEST
        msg = mavlink.MAVLink_mission_write_partial_list_message(
            self.target_system, self.target_component, self._first, self._last, mission_type)
        return self._send(now_s, msg, self._command_wait())

    def start_download(self, now_s: float, *, mission_type: int = MAV_MISSION_TYPE_MISSION) -> list[Any]:
        self._begin(Operation.DOWNLOAD, now_s, mission_type)
        self.step = Step.WAIT_COUNT
        msg = mavlink.MAVLink_mission_request_list_message(self.target_system, self.target_component, mission_type)
        return self._send(now_s, msg, self._command_wait())

    def start_clear(self, now_s: float, *, mission_type: int = MAV_MISSION_TYPE_MISSION) -> list[Any]:
        self._begin(Operation.CLEAR, now_s, mission_type)
        self.step = Step.WAIT_ACK
        msg = mavlink.MAVLink_mission_clear_all_message(self.target_system, self.target_component, mission_type)
        return self._send(now_s, msg, self._command_wait())

    def start_set_current(self, now_s: float, seq: int) -> list[Any]:
        """MISSION_SET_CURRENT; done when MISSION_CURRENT reports ``seq``."""
        if not 0 <= seq <= MAX_ITEMS:
            raise MissionValidationError(f"set current: seq {seq} out of range")
        self._begin(Operation.SET_CURRENT, now_s, MAV_MISSION_TYPE_MISSION)
        self.step = Step.WAIT_CURRENT
        self._current_target = seq
        msg = mavlink.MAVLink_mission_set_current_message(self.target_system, self.target_component, seq)
        return self._send(now_s, msg, self._command_wait())

    def cancel(self, now_s: float) -> list[Any]:
        """Abort the running operation: MISSION_ACK(OPERATION_CANCELLED) to the vehicle."""
        if not self.busy:
            return []
        ack = self._ack(MissionResult.OPERATION_CANCELLED)
        self._finish(MissionResult.CANCELLED, "cancelled by the client")
        return [ack]

    # --- events -------------------------------------------------------------------------
    def on_tick(self, now_s: float) -> list[Any]:
        """Call when time passes without a message (at least at ``deadline_s``)."""
        if not self.busy or now_s < self.deadline_s:
            return []
        uploading = self.operation in (Operation.UPLOAD, Operation.PARTIAL_WRITE)
        self._tries += 1
        item_step = self.step in (Step.SEND_ITEMS, Step.REQUEST_ITEMS)
        # give up after `retries` timeouts, but never before the patience of the fixed timeouts
        patience_s = (self.retries + 1) * (self.item_timeout_s if item_step else self.timeout_s)
        stalled = self._tries > self.retries and now_s - self._progress_s >= patience_s - 1e-9
        if stalled or now_s >= self.give_up_s:
            why = (f"no progress after {self.retries} retries" if stalled else
                   f"not done within the transfer's deadline of {self.give_up_s - self._started_s:.1f} s")
            if self._ignored_error is not None:  # it was not stale after all
                self._finish(self._ignored_error, f"and {why} ({self.step.value})")
            else:
                self._finish(MissionResult.TIMEOUT, f"{why} ({self.step.value})")
            # tell the vehicle to stop waiting for items (the protocol's way; ArduCopter 4.7
            # ignores it and keeps the upload open until its own 8 s timeout, docs/link.md)
            return [self._ack(MissionResult.OPERATION_CANCELLED)] if uploading else []
        self._resends += 1
        if item_step:
            self._copies += 1
        log.debug("mission %s: timeout in %s, resend %d/%d", self.operation.value, self.step.value,  # type: ignore[union-attr]
                  self._tries, self.retries)
        if self.step is Step.SEND_ITEMS:
            # go back to what the vehicle last asked for and send up to our newest item again
            self._resent = True
            out = [item_to_msg(self._items[q - self._first], self.target_system, self.target_component)
                   for q in range(max(self._requested, self._first), self._highest + 1)]
            self._last_item_seq = self._highest
            self._last_sent = out[-1]
            self._arm(now_s, self._item_wait())
            return out
        wait = self._item_wait() if item_step else self._command_wait()
        return self._send(now_s, self._last_sent, wait)

    def on_message(self, now_s: float, msg: Any) -> list[Any]:
        """Feed one received message; returns the messages to send (often none)."""
        if not self.busy or msg is None:
            return self.on_tick(now_s) if self.busy else []
        if not self._relevant(msg):
            return self.on_tick(now_s)
        kind = msg.get_type()
        handler = _HANDLERS.get((self.step, kind))
        out = handler(self, now_s, msg) if handler else []
        return out + (self.on_tick(now_s) if self.busy else [])

    # --- filtering ----------------------------------------------------------------------
    def _relevant(self, msg: Any) -> bool:
        if msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component not in (0, msg.get_srcComponent()):
            return False
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, self.own_system):
            return False
        tc = getattr(msg, "target_component", None)
        if tc is not None and tc not in (0, self.own_component):
            return False
        mt = getattr(msg, "mission_type", None)
        return mt is None or mt == self.mission_type

    # --- helpers ------------------------------------------------------------------------
    def _send(self, now_s: float, msg: Any, wait_s: float) -> list[Any]:
        self._last_sent = msg
        self._arm(now_s, wait_s)
        return [msg]

    def _arm(self, now_s: float, wait_s: float) -> None:
        """Run the timer for ``wait_s``, but never past the operation's total deadline."""
        self.deadline_s = min(now_s + wait_s, self.give_up_s)

    def _item_wait(self) -> float:
        """Item timeout: fixed, or (adaptive) srtt + 4·rttvar clamped to [min, item_timeout_s]."""
        if not self.adaptive_timeout or self._srtt is None:
            return self.item_timeout_s
        return min(self.item_timeout_s, max(self.min_item_timeout_s, self._srtt + 4.0 * self._rttvar))

    def _command_wait(self) -> float:
        """Wait for the answer to a command: ``timeout_s``, or (adaptive, once round trips were
        measured) 4 item timeouts but at least 0.1 s (the vehicle may do work before answering)."""
        if not self.adaptive_timeout or self._srtt is None:
            return self.timeout_s
        return min(self.timeout_s, max(0.1, 4.0 * self._item_wait()))

    def _advanced(self, now_s: float) -> None:
        self._tries = 0
        self._progress_s = now_s

    def _rtt_sample(self, now_s: float) -> None:
        """Karn's rule: only answers to a message sent once are timed."""
        if self._sent_at is None or self._copies != 1:
            return
        rtt = max(0.0, now_s - self._sent_at)
        if self._srtt is None:
            self._srtt, self._rttvar = rtt, rtt / 2.0
        else:
            self._rttvar = 0.75 * self._rttvar + 0.25 * abs(self._srtt - rtt)
            self._srtt = 0.875 * self._srtt + 0.125 * rtt

    def _send_item(self, now_s: float, seq: int) -> list[Any]:
        self._last_item_seq = seq
        item = self._items[seq - self._first]
        return self._send(now_s, item_to_msg(item, self.target_system, self.target_component), self._item_wait())

    def _ack(self, result: MissionResult) -> Any:
        return mavlink.MAVLink_mission_ack_message(self.target_system, self.target_component,
                                                   int(result), self.mission_type)

    def _finish(self, result: MissionResult, detail: str = "", *, ack_lost: bool = False) -> None:
        """The one place an operation ends."""
        items = tuple(self._received) if self.operation is Operation.DOWNLOAD and result.ok else ()
        self.outcome = TransferOutcome(operation=self.operation, result=result, items=items,  # type: ignore[arg-type]
                                       ack_lost=ack_lost, detail=detail, resends=self._resends)
        self.step = Step.DONE
        self.deadline_s = math.inf
        level = logging.DEBUG if result.ok else logging.WARNING
        log.log(level, "mission %s finished: %s%s", self.operation.value, result.mav_name,  # type: ignore[union-attr]
                f" ({detail})" if detail else "")

    # --- upload / partial write ---------------------------------------------------------
    def _on_request(self, now_s: float, msg: Any) -> list[Any]:
        seq = int(msg.seq)
        if seq < self._first or seq > self._last:
            log.debug("ignoring request for seq %d outside %d..%d", seq, self._first, self._last)
            return []
        if seq > self._highest + 1:
            log.debug("ignoring request for seq %d, next is %d (stale?)", seq, self._highest + 1)
            return []
        self.step = Step.SEND_ITEMS
        if seq > self._requested:  # real progress: the vehicle holds everything before seq
            if seq == self._highest + 1 and self._highest >= self._first:
                self._rtt_sample(now_s)
            self._requested = seq
            self._advanced(now_s)
            self._resent = False
            if seq > self._highest:
                self._highest = seq
                self._copies = 1
                self._sent_at = now_s
        else:
            # a re-request: answer it, but it is no progress, so the timer is not restarted (a
            # peer asking for item 0 forever ends in TIMEOUT like a silent one)
            self._resends += 1
            self._last_item_seq = seq
            return [item_to_msg(self._items[seq - self._first], self.target_system, self.target_component)]
        return self._send_item(now_s, seq)

    #: how far ahead of the vehicle's last request items may be sent unrequested
    MAX_AHEAD = 8

    def _on_upload_ack(self, now_s: float, msg: Any) -> list[Any]:
        result = MissionResult.from_wire(msg.type)
        all_sent = self.step is Step.SEND_ITEMS and self._highest == self._last
        if result is MissionResult.INVALID_SEQUENCE:
            # Not fatal. After we re-sent the window, a refusal most likely means the vehicle
            # holds those items and waits for the next (its request was lost): send the next
            # item now instead of waiting for its re-request (ArduPilot re-asks only every
            # second). A wrong guess costs one refused item: the next timeout re-sends everything
            # from the vehicle's last request on, so the vehicle always gets what it expects.
            if (self.step is Step.SEND_ITEMS and self._resent and self._highest < self._last
                    and self._highest - self._requested < self.MAX_AHEAD):
                log.debug("INVALID_SEQUENCE after a resend: sending %d unrequested", self._highest + 1)
                self._resent = False
                self._highest += 1
                self._copies = 1
                self._sent_at = None
                return self._send_item(now_s, self._highest)
            log.debug("INVALID_SEQUENCE during upload (not fatal)")
            return []
        if result.ok:
            if self.operation is Operation.UPLOAD and self._count == 0:
                self._finish(MissionResult.ACCEPTED)
            elif all_sent and self._requested == self._last:
                self._finish(MissionResult.ACCEPTED)
            elif all_sent:  # the last item was pushed, never requested: most likely fine, verify
                self._finish(MissionResult.ACCEPTED, "last item sent unrequested; verify by read-back",
                             ack_lost=True)
            else:
                log.debug("ignoring ACCEPTED ack before all items were requested (stale)")
            return []
        if result is MissionResult.ERROR and all_sent:
            # ArduPilot answers a re-sent (or network-duplicated) final item with ERROR ("not
            # receiving"): it had most likely finished, and its ACCEPTED was lost or is late.
            # Reported as unconfirmed: MissionClient then verifies by read-back.
            self._finish(MissionResult.ACCEPTED, "final ACK lost or late; verify by read-back", ack_lost=True)
            return []
        if result is MissionResult.ERROR and self.step is Step.WAIT_FIRST_REQUEST:
            # most likely ArduPilot's answer to a late duplicate of the previous upload's final
            # item; a real refusal repeats, and is reported if the vehicle never asks for an item
            log.debug("MISSION_ACK(ERROR) before the first request: taken for stale")
            self._ignored_error = result
            return []
        self._finish(result, f"at item {max(self._highest, self._first)}" if self._highest >= self._first else "")
        return []

    # --- download ------------------------------------------------------------------------
    def _on_count(self, now_s: float, msg: Any) -> list[Any]:
        self._count = int(msg.count)
        self._advanced(now_s)
        self.give_up_s = self._started_s + self._patience(self._count)
        if self._count == 0:
            ack = self._ack(MissionResult.ACCEPTED)
            self._finish(MissionResult.ACCEPTED)
            return [ack]
        self.step = Step.REQUEST_ITEMS
        return self._request(now_s, 0)

    def _request(self, now_s: float, seq: int) -> list[Any]:
        msg = mavlink.MAVLink_mission_request_int_message(self.target_system, self.target_component,
                                                          seq, self.mission_type)
        self._copies = 1
        self._sent_at = now_s
        return self._send(now_s, msg, self._item_wait())

    def _on_item(self, now_s: float, msg: Any) -> list[Any]:
        seq = int(msg.seq)
        if seq != len(self._received):
            log.debug("ignoring item %d, expected %d", seq, len(self._received))
            return []
        try:  # never keep an item our own upload would refuse
            item = item_from_msg(msg)
            validate_items([item], mission_type=self.mission_type, first_seq=seq)
        except (MissionValidationError, ValueError, TypeError) as exc:
            ack = self._ack(MissionResult.INVALID)
            self._finish(MissionResult.INVALID, f"the vehicle sent {exc}")
            return [ack]
        self._received.append(item)
        self._rtt_sample(now_s)
        self._advanced(now_s)
        if len(self._received) == self._count:
            ack = self._ack(MissionResult.ACCEPTED)
            self._finish(MissionResult.ACCEPTED)
            return [ack]
        return self._request(now_s, seq + 1)

    def _on_download_ack(self, now_s: float, msg: Any) -> list[Any]:
        result = MissionResult.from_wire(msg.type)
        if result.ok or result is MissionResult.INVALID_SEQUENCE:
            return []  # stale ack of an earlier transfer / reply to a duplicate request
        if result in (MissionResult.ERROR, MissionResult.OPERATION_CANCELLED):
            # ArduPilot's answer to a late duplicate of an upload's final item ("not receiving"),
            # or its 8 s timeout of an abandoned upload, can arrive here; a download that really
            # fails stops answering and times out (and then reports this result)
            log.debug("MISSION_ACK(%s) during download: taken for stale", result.name)
            self._ignored_error = result
            return []
        self._finish(result, f"after {len(self._received)} of {self._count} items")
        return []

    # --- clear / set current ---------------------------------------------------------------
    def _on_clear_ack(self, now_s: float, msg: Any) -> list[Any]:
        result = MissionResult.from_wire(msg.type)
        if result is MissionResult.INVALID_SEQUENCE:
            return []
        self._finish(result)
        return []

    def _on_current(self, now_s: float, msg: Any) -> list[Any]:
        if int(msg.seq) == self._current_target:
            self._finish(MissionResult.ACCEPTED)
        return []


_HANDLERS = {
    (Step.WAIT_FIRST_REQUEST, "MISSION_REQUEST"): MissionTransferClient._on_request,
    (Step.WAIT_FIRST_REQUEST, "MISSION_REQUEST_INT"): MissionTransferClient._on_request,
    (Step.WAIT_FIRST_REQUEST, "MISSION_ACK"): MissionTransferClient._on_upload_ack,
    (Step.SEND_ITEMS, "MISSION_REQUEST"): MissionTransferClient._on_request,
    (Step.SEND_ITEMS, "MISSION_REQUEST_INT"): MissionTransferClient._on_request,
    (Step.SEND_ITEMS, "MISSION_ACK"): MissionTransferClient._on_upload_ack,
    (Step.WAIT_COUNT, "MISSION_COUNT"): MissionTransferClient._on_count,
    (Step.WAIT_COUNT, "MISSION_ACK"): MissionTransferClient._on_download_ack,
    (Step.REQUEST_ITEMS, "MISSION_ITEM_INT"): MissionTransferClient._on_item,
    (Step.REQUEST_ITEMS, "MISSION_ITEM"): MissionTransferClient._on_item,
    (Step.REQUEST_ITEMS, "MISSION_ACK"): MissionTransferClient._on_download_ack,
    (Step.WAIT_ACK, "MISSION_ACK"): MissionTransferClient._on_clear_ack,
    (Step.WAIT_CURRENT, "MISSION_CURRENT"): MissionTransferClient._on_current,
}
