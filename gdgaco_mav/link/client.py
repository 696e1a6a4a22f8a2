"""Mission operations over a :class:`MavlinkLink`: the only place with real time.

:class:`MissionClient` drives the :class:`MissionTransferClient` state machine with the link's
clock and transport, blocking::

    with MavlinkLink.open(url, params=cfg.link) as link:
        link.wait_heartbeat()
        client = MissionClient(link, params=cfg.link)
        client.upload(mission, verify=True, progress=print)   # raises MissionTransferError
        items = client.download()

or without blocking, for a caller that has its own receive loop (the companion runner: its ticks
go on while a transfer is in flight). Each operation is also a *step generator*
(``upload_steps``, ``replace_steps``, ``write_partial_steps``, ``verify_steps``, ``download_steps``,
``set_current_steps``; compose them with ``yield from``); :meth:`MissionClient.start` sends its first message and returns
a :class:`MissionTask`, which the caller feeds with every received message
(:meth:`MissionTask.on_message`) and with the passing time (:meth:`MissionTask.on_tick`, at least
at :attr:`MissionTask.deadline_s`)::

    task = client.start(client.upload_steps(mission))
    while not task.done:
        msg = link.recv(min(0.05, max(0.0, task.deadline_s - link.clock())))
        task.on_message(msg) if msg is not None else task.on_tick()
    outcome = task.result()                               # raises MissionTransferError

The blocking methods are exactly that loop over the same generators: one sequence of operations,
retries and read-backs for both.

Every method raises :class:`~gdgaco_mav.errors.MissionTransferError` (``.result`` a
:class:`MissionResult`) on failure. After a failed upload the vehicle may hold a mix of new and
old items (ArduPilot does not roll back): upload the whole mission again.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import Any

from gdgaco_mav.config import LinkParams
from gdgaco_mav.errors import LinkError, MissionTransferError
from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.link.transfer import MissionTransferClient, Operation, Progress, TransferOutcome
from gdgaco_mav.link.verify import readback_differences, storage_losses, stored_item
from gdgaco_mav.mission.items import MAV_MISSION_TYPE_MISSION, MissionItem
from gdgaco_mav.mission.mission import Mission

log = logging.getLogger(__name__)

ProgressCallback = Callable[[Progress], None]

#: wait at most this long in one recv, so progress and heartbeats keep flowing
_MAX_WAIT_S = 0.1

#: upload refusals that mean "not ready yet, ask again later" (retried by :meth:`MissionClient.upload`)
NOT_READY_RESULTS = frozenset({MissionResult.NO_SPACE, MissionResult.DENIED})


class MissionClient:
    """Mission upload/download/clear/set-current/partial-write over one link, one at a time."""

    def __init__(self, link: Any, *, params: LinkParams | None = None, timeout_s: float | None = None,
                 item_timeout_s: float | None = None, retries: int | None = None,
                 not_ready_retries: int = 6, not_ready_wait_s: float = 2.0) -> None:
        self.link = link
        self.not_ready_retries = not_ready_retries  #: see :meth:`upload`
        self.not_ready_wait_s = not_ready_wait_s
        #: the items this client last put on the vehicle completely (what :meth:`replace` diffs against)
        self.on_vehicle: tuple[MissionItem, ...] | None = None
        self.last_replace: ReplacePlan | None = None
        self._progress: ProgressCallback | None = None  # of the operation in progress
        self._progress_done = -1
        if params is None:
            params = LinkParams()
        kw: dict[str, Any] = dict(timeout_s=params.transfer_timeout_s, item_timeout_s=params.item_timeout_s,
                                  retries=params.retries, adaptive_timeout=params.adaptive_item_timeout,
                                  min_item_timeout_s=params.min_item_timeout_s)
        for k, v in (("timeout_s", timeout_s), ("item_timeout_s", item_timeout_s), ("retries", retries)):
            if v is not None:
                kw[k] = v
        self.machine = MissionTransferClient(own_system=link.system_id, own_component=link.component_id,
                                             target_system=link.target_system,
                                             target_component=link.target_component, **kw)

    def autopilot(self) -> str:
        """"ardupilot" or "px4" from the heartbeat seen so far (ArduPilot when unknown)."""
        return "px4" if self.link.telemetry.state.is_px4 else "ardupilot"

    # --- driving the machine ----------------------------------------------------------------
    def start(self, steps: Steps) -> "MissionTask":
        """Start a step generator (``client.upload_steps(...)``...) without blocking: its first
        message goes out now; the caller drives the returned :class:`MissionTask`."""
        return MissionTask(self, steps)

    def _drive(self, steps: Steps) -> Any:
        """Run a step generator to its end on the link (the blocking form of every operation)."""
        task = MissionTask(self, steps)
        try:
            while not task.done:
                msg = self.link.recv(min(_MAX_WAIT_S, max(0.0, task.deadline_s - self.link.clock())))
                if msg is not None:
                    task.on_message(msg)
                else:
                    task.on_tick()
        except MissionTransferError:
            raise
        except LinkError as exc:  # the transport failed under the transfer
            task.abandon(str(exc))
        except BaseException:
            task.cancel("interrupted")  # Ctrl-C, a bug: tell the vehicle, then re-raise
            raise
        return task.result()

    def _op(self, first: list[Any], progress: ProgressCallback | None = None) -> Steps:
        """One operation of the machine, just started (``first``: its first messages), to its end:
        its outcome, or MissionTransferError when it did not end ACCEPTED."""
        self._progress = progress
        self._progress_done = -1
        self.link.send_all(first)
        yield None  # resumed once the machine finished
        self._progress = None
        return self.machine.raise_for_result()

    # --- operations ---------------------------------------------------------------------------
    def upload(self, mission: Mission | Sequence[MissionItem], *, verify: bool = False,
               progress: ProgressCallback | None = None,
               mission_type: int = MAV_MISSION_TYPE_MISSION, not_ready_retries: int | None = None,
               not_ready_wait_s: float | None = None) -> TransferOutcome:
        """Upload all items; with ``verify`` (or when the final ACK was lost) read back and compare.

        A refusal a vehicle gives while it is not ready (:data:`NOT_READY_RESULTS`: ArduPilot
        answers NO_SPACE until its mission storage is initialised, about a second after boot —
        retried only while the vehicle has no home; DENIED while another transfer runs) is retried
        after ``not_ready_wait_s``, at most ``not_ready_retries`` times, each logged with the
        reason; then the last error is raised saying how often and for how long."""
        return self._drive(self.upload_steps(mission, verify=verify, progress=progress, mission_type=mission_type,
                                             not_ready_retries=not_ready_retries, not_ready_wait_s=not_ready_wait_s))

    def upload_steps(self, mission: Mission | Sequence[MissionItem], *, verify: bool = False,
                     progress: ProgressCallback | None = None,
                     mission_type: int = MAV_MISSION_TYPE_MISSION, not_ready_retries: int | None = None,
                     not_ready_wait_s: float | None = None) -> Steps:
        """:meth:`upload` as a step generator (returns the outcome)."""
        if isinstance(mission, Mission):
            items, autopilot = tuple(mission.items), mission.autopilot
        else:
            items, autopilot = tuple(mission), self.autopilot()
        for it in items[1 if autopilot == "ardupilot" else 0:]:
            for loss in storage_losses(it, autopilot=autopilot):  # e.g. a fractional hold time
                log.warning("%s will store it differently: %s", autopilot, loss)
        retries = self.not_ready_retries if not_ready_retries is None else not_ready_retries
        wait_s = self.not_ready_wait_s if not_ready_wait_s is None else not_ready_wait_s
        t0 = self.link.clock()
        attempt = 0
        while True:
            attempt += 1
            try:
                outcome = yield from self._op(self.machine.start_upload(self.link.clock(), items,
                                                                        mission_type=mission_type), progress)
                break
            except MissionTransferError as exc:
                if exc.result not in NOT_READY_RESULTS or (
                        exc.result is MissionResult.NO_SPACE and self.link.telemetry.state.has_home):
                    raise  # a vehicle with a home that says NO_SPACE means it: the mission is too long
                why = self._not_ready_reason(exc.result)
                if attempt > retries:
                    raise MissionTransferError(
                        f"{exc} — refused {attempt} times over {self.link.clock() - t0:.0f} s ({why})",
                        result=exc.result) from None
                log.warning("upload refused with %s (%s): retrying in %g s (retry %d of %d)",
                            exc.result.mav_name, why, wait_s, attempt, retries)
                yield self.link.clock() + wait_s  # the link stays alive meanwhile (the caller receives)
        self.on_vehicle = None  # known again once verified (or trusted: the ACK said ACCEPTED)
        if verify or outcome.ack_lost:
            yield from self.verify_steps(items, autopilot=autopilot, mission_type=mission_type)
        if mission_type == MAV_MISSION_TYPE_MISSION:
            self.on_vehicle = items
        return outcome

    def _not_ready_reason(self, result: MissionResult) -> str:
        if result is MissionResult.DENIED:
            return "another mission transfer is in progress on the vehicle"
        s = self.link.telemetry.state
        if not s.has_home:
            return "the vehicle has no home yet: its mission storage is not ready shortly after boot"
        return "mission storage not ready (ArduPilot says NO_SPACE for a few seconds after boot)"

    def verify(self, items: Sequence[MissionItem], *, autopilot: str | None = None,
               mission_type: int = MAV_MISSION_TYPE_MISSION) -> None:
        """Download and compare with ``items``; a difference raises VERIFY_MISMATCH."""
        self._drive(self.verify_steps(items, autopilot=autopilot, mission_type=mission_type))

    def verify_steps(self, items: Sequence[MissionItem], *, autopilot: str | None = None,
                     mission_type: int = MAV_MISSION_TYPE_MISSION) -> Steps:
        got = yield from self.download_steps(mission_type=mission_type)
        diffs = readback_differences(items, got, autopilot=autopilot or self.autopilot())
        if diffs:
            raise MissionTransferError("mission read-back differs from the upload: " + "; ".join(diffs),
                                       result=MissionResult.VERIFY_MISMATCH)

    def download(self, *, progress: ProgressCallback | None = None,
                 mission_type: int = MAV_MISSION_TYPE_MISSION) -> tuple[MissionItem, ...]:
        return self._drive(self.download_steps(progress=progress, mission_type=mission_type))

    def download_steps(self, *, progress: ProgressCallback | None = None,
                       mission_type: int = MAV_MISSION_TYPE_MISSION) -> Steps:
        outcome = yield from self._op(self.machine.start_download(self.link.clock(), mission_type=mission_type),
                                      progress)
        return outcome.items

    def clear(self, *, mission_type: int = MAV_MISSION_TYPE_MISSION) -> None:
        self._drive(self._op(self.machine.start_clear(self.link.clock(), mission_type=mission_type)))

    def set_current(self, seq: int) -> None:
        self._drive(self.set_current_steps(seq))

    def set_current_steps(self, seq: int) -> Steps:
        yield from self._op(self.machine.start_set_current(self.link.clock(), seq))

    def write_partial(self, items: Sequence[MissionItem], *, verify: bool = False,
                      mission_type: int = MAV_MISSION_TYPE_MISSION) -> TransferOutcome:
        """Replace items ``items[0].seq .. items[-1].seq`` in place (MISSION_WRITE_PARTIAL_LIST);
        with ``verify`` (or when the final ACK was lost, as :meth:`upload`) read back and compare."""
        return self._drive(self.write_partial_steps(items, verify=verify, mission_type=mission_type))

    def write_partial_steps(self, items: Sequence[MissionItem], *, verify: bool = False,
                            mission_type: int = MAV_MISSION_TYPE_MISSION) -> Steps:
        outcome = yield from self._op(self.machine.start_partial_write(self.link.clock(), items,
                                                                       mission_type=mission_type))
        if verify or outcome.ack_lost:
            got = yield from self.download_steps(mission_type=mission_type)
            first = items[0].seq
            window = got[first:first + len(items)]
            diffs = readback_differences(list(items), list(window), autopilot=self.autopilot(),
                                         home_item=first == 0 and self.autopilot() == "ardupilot")
            if diffs:
                raise MissionTransferError("partial write read-back differs: " + "; ".join(diffs),
                                           result=MissionResult.VERIFY_MISMATCH)
        return outcome

    # --- in-flight replacement -------------------------------------------------------------------
    def replace(self, mission: Mission | Sequence[MissionItem], *, current_seq: int | None,
                progress: ProgressCallback | None = None) -> TransferOutcome:
        """Put ``mission`` on the vehicle the way ArduPilot takes it best while it flies one.

        When the vehicle holds a mission this client uploaded, only the items whose stored form
        changed are written (MISSION_WRITE_PARTIAL_LIST): first the items a longer mission adds
        (one append each, beyond the old end), then the changed items after the one being flown
        (``current_seq``), that one last, so the vehicle keeps flying a consistent target until
        its own item is replaced (ArduCopter/Rover restart the current command whenever it or the
        next few change: "Auto mission changed, restarted command"). Otherwise (first upload, a
        shorter mission, PX4, unknown current item): the whole mission. :attr:`last_replace` says
        what was written."""
        return self._drive(self.replace_steps(mission, current_seq=current_seq, progress=progress))

    def replace_steps(self, mission: Mission | Sequence[MissionItem], *, current_seq: int | None,
                      progress: ProgressCallback | None = None) -> Steps:
        """:meth:`replace` as a step generator (returns the outcome)."""
        items = tuple(mission.items) if isinstance(mission, Mission) else tuple(mission)
        autopilot = mission.autopilot if isinstance(mission, Mission) else self.autopilot()
        plan = plan_replacement(self.on_vehicle, items, current_seq=current_seq, autopilot=autopilot)
        self.last_replace = plan
        if plan.full:
            log.info("replacing the mission: whole upload (%s)", plan.reason)
            return (yield from self.upload_steps(mission, progress=progress))
        log.info("replacing the mission: partial writes %s (%s)", list(plan.ranges), plan.reason)
        outcome = None
        self.on_vehicle = None  # a mix until every write is through
        for first, last in plan.ranges:
            outcome = yield from self._op(self.machine.start_partial_write(self.link.clock(), items[first:last + 1]),
                                          progress)
        self.on_vehicle = items
        if outcome is None:  # nothing changed
            return TransferOutcome(operation=Operation.PARTIAL_WRITE, result=MissionResult.ACCEPTED)
        return outcome


#: what a step generator yields: None = "resume me when the machine's operation has ended", a
#: float = "resume me at this time of the link's clock"; it returns the operation's result
Steps = Generator["float | None", None, Any]


class MissionTask:
    """A step generator of :class:`MissionClient` driven by its caller's receive loop.

    Nothing here blocks or receives: the caller feeds every message it receives
    (:meth:`on_message`; messages that are not for the transfer are ignored by the machine) and
    calls :meth:`on_tick` when nothing came, at least at :attr:`deadline_s`. The machine's
    answers go out through the client's link. ``done`` once the generator returned (``value``)
    or failed (``error``, a :class:`MissionTransferError`; a transport failure under the
    transfer is one with CONNECTION_ERROR); :meth:`result` returns the one or raises the other.
    """

    def __init__(self, client: MissionClient, steps: Steps) -> None:
        self.client = client
        self.link = client.link
        self.machine = client.machine
        self._steps = steps
        self._until: float | None = None  # sleeping until this time of the link's clock
        self.done = False
        self.value: Any = None
        self.error: MissionTransferError | None = None
        self._advance()

    @property
    def deadline_s(self) -> float:
        """When :meth:`on_tick` must next run (the link's clock; inf when done)."""
        if self.done:
            return math.inf
        return self._until if self._until is not None else self.machine.deadline_s

    @property
    def operation(self) -> str:
        """The operation in progress ("upload", "partial write", "download"...; "wait" between tries)."""
        if self.done:
            return "done"
        if self._until is not None:
            return "wait"
        return self.machine.operation.value if self.machine.operation is not None else ""

    def result(self) -> Any:
        if not self.done:
            raise RuntimeError("the mission task is still running")
        if self.error is not None:
            raise self.error
        return self.value

    # --- feeding -------------------------------------------------------------------------------
    def on_message(self, msg: Any) -> None:
        """One received message (anything: what is not for the transfer is ignored)."""
        if self.done:
            return
        if msg is None or self._until is not None or not self.machine.busy:
            self.on_tick()
            return
        self._send(self.machine.on_message(self.link.clock(), msg))

    def on_tick(self) -> None:
        """Time passed without a message."""
        if self.done:
            return
        now = self.link.clock()
        if self._until is not None:
            if now >= self._until:
                self._until = None
                self._advance()
            return
        if self.machine.busy:
            self._send(self.machine.on_tick(now))

    def cancel(self, why: str = "cancelled") -> None:
        """Stop now: MISSION_ACK(OPERATION_CANCELLED) to the vehicle when an operation runs; the
        task ends with CANCELLED. (On ArduPilot what was written so far stays written.)"""
        if self.done:
            return
        out = self.machine.cancel(self.link.clock()) if self.machine.busy else []
        self._steps.close()
        try:
            self.link.send_all(out)
        except Exception:  # pragma: no cover - the link is already gone
            pass
        self._end(error=MissionTransferError(f"mission {self.operation} cancelled ({why})",
                                             result=MissionResult.CANCELLED))

    def abandon(self, why: str) -> None:
        """The transport failed (or was replaced) under the transfer: end with CONNECTION_ERROR,
        sending nothing."""
        if self.done:
            return
        op = self.machine.operation.value if self.machine.operation is not None else "transfer"
        if self.machine.busy:
            self.machine.cancel(self.link.clock())
        self._steps.close()
        self._end(error=MissionTransferError(f"mission {op} failed: CONNECTION_ERROR ({why})",
                                             result=MissionResult.CONNECTION_ERROR))

    # --- inside ----------------------------------------------------------------------------------
    def _send(self, out: list[Any]) -> None:
        try:
            self.link.send_all(out)
        except MissionTransferError:
            raise
        except LinkError as exc:
            self.abandon(str(exc))
            return
        c = self.client
        if c._progress is not None:
            p = self.machine.progress
            if p.done != c._progress_done:
                c._progress_done = p.done
                c._progress(p)
        if self.machine.finished:
            self._advance()

    def _advance(self) -> None:
        """Resume the generator until it waits again or ends."""
        try:
            while True:
                wait = next(self._steps)
                if wait is None:
                    if self.machine.busy:
                        return
                    continue  # (the operation ended already)
                if self.link.clock() < wait:
                    self._until = float(wait)
                    return
        except StopIteration as stop:
            self._end(value=stop.value)
        except MissionTransferError as exc:
            self._end(error=exc)
        except LinkError as exc:  # sending the first message of an operation failed
            self.abandon(str(exc))

    def _end(self, *, value: Any = None, error: MissionTransferError | None = None) -> None:
        self.done = True
        self._until = None
        self.value, self.error = value, error
        self.client._progress = None


@dataclass(frozen=True, slots=True, kw_only=True)
class ReplacePlan:
    """How a mission replaces the one on the vehicle: ``full`` upload, or partial writes of
    ``ranges`` (inclusive seq ranges, in the order written)."""

    full: bool
    ranges: tuple[tuple[int, int], ...] = ()
    reason: str = ""

    @property
    def items_written(self) -> int:
        return sum(b - a + 1 for a, b in self.ranges)


def plan_replacement(old: Sequence[MissionItem] | None, new: Sequence[MissionItem], *, current_seq: int | None,
                     autopilot: str = "ardupilot") -> ReplacePlan:
    """Which items to write to turn ``old`` (on the vehicle) into ``new`` (see :meth:`MissionClient.replace`)."""
    if autopilot != "ardupilot":
        return ReplacePlan(full=True, reason="partial writes are used on ArduPilot only")
    if old is None:
        return ReplacePlan(full=True, reason="the mission on the vehicle is not known")
    if len(new) < len(old):  # a partial write cannot shorten the mission
        return ReplacePlan(full=True, reason=f"{len(old)} items on the vehicle, {len(new)} new")
    if current_seq is None or not 0 < current_seq < len(old):
        return ReplacePlan(full=True, reason="the item being flown is not known")
    changed = [i for i in range(1, len(old))  # item 0 is home: never written
               if readback_differences([old[i]], [stored_item(new[i], autopilot=autopilot)], autopilot=autopilot,
                                       home_item=False)]
    # a longer mission grows one item per partial write (ArduPilot takes end_index = count: an
    # append), beyond the old end, where the vehicle is not flying, before anything else changes
    appends = [(i, i) for i in range(len(old), len(new))]
    if not changed and not appends:
        return ReplacePlan(full=False, ranges=(), reason="no item changed")
    after = [i for i in changed if i > current_seq]
    upto = [i for i in changed if i <= current_seq]
    ranges = appends + [r for r in (_span(after), _span(upto)) if r is not None]
    grown = f", {len(appends)} appended" if appends else ""
    return ReplacePlan(full=False, ranges=tuple(ranges),
                       reason=f"{len(changed)} of {len(old)} items changed{grown}, item {current_seq} being flown")


def _span(seqs: list[int]) -> tuple[int, int] | None:
    return (min(seqs), max(seqs)) if seqs else None
