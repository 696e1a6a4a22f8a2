"""Blocking mission operations over a :class:`MavlinkLink`: the only place with real time.

:class:`MissionClient` drives the :class:`MissionTransferClient` state machine with the link's
clock and transport::

    with MavlinkLink.open(url, params=cfg.link) as link:
        link.wait_heartbeat()
        client = MissionClient(link, params=cfg.link)
        client.upload(mission, verify=True, progress=print)   # raises MissionTransferError
        items = client.download()

Every method raises :class:`~gdgaco_mav.errors.MissionTransferError` (``.result`` a
:class:`MissionResult`) on failure. After a failed upload the vehicle may hold a mix of new and
old items (ArduPilot does not roll back): upload the whole mission again.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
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
    def _run(self, first: list[Any], progress: ProgressCallback | None) -> TransferOutcome:
        m = self.machine
        self.link.send_all(first)
        last_done = -1
        try:
            while not m.finished:
                now = self.link.clock()
                wait = min(_MAX_WAIT_S, max(0.0, m.deadline_s - now))
                msg = self.link.recv(wait)
                now = self.link.clock()
                out = m.on_message(now, msg) if msg is not None else m.on_tick(now)
                self.link.send_all(out)
                if progress is not None:
                    p = m.progress
                    if p.done != last_done:
                        last_done = p.done
                        progress(p)
        except MissionTransferError:
            raise
        except LinkError as exc:  # the transport failed under the transfer
            if m.busy:
                m.cancel(self.link.clock())
            raise MissionTransferError(f"mission {m.operation.value} failed: CONNECTION_ERROR ({exc})",  # type: ignore[union-attr]
                                       result=MissionResult.CONNECTION_ERROR) from None
        except BaseException:
            if m.busy:  # interrupted (Ctrl-C, link error): tell the vehicle, then re-raise
                try:
                    self.link.send_all(m.cancel(self.link.clock()))
                except Exception:  # pragma: no cover - the link is already gone
                    pass
            raise
        assert m.outcome is not None
        return m.outcome

    def _checked(self, first: list[Any], progress: ProgressCallback | None) -> TransferOutcome:
        self._run(first, progress)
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
                outcome = self._checked(self.machine.start_upload(self.link.clock(), items,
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
                self._pump(wait_s)
        self.on_vehicle = None  # known again once verified (or trusted: the ACK said ACCEPTED)
        if verify or outcome.ack_lost:
            self.verify(items, autopilot=autopilot, mission_type=mission_type)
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

    def _pump(self, duration_s: float) -> None:
        """Keep the link alive (heartbeats, telemetry) for ``duration_s``."""
        end = self.link.clock() + duration_s
        while self.link.clock() < end:
            self.link.recv(min(_MAX_WAIT_S, max(0.0, end - self.link.clock())))

    def verify(self, items: Sequence[MissionItem], *, autopilot: str | None = None,
               mission_type: int = MAV_MISSION_TYPE_MISSION) -> None:
        """Download and compare with ``items``; a difference raises VERIFY_MISMATCH."""
        got = self.download(mission_type=mission_type)
        diffs = readback_differences(items, got, autopilot=autopilot or self.autopilot())
        if diffs:
            raise MissionTransferError("mission read-back differs from the upload: " + "; ".join(diffs),
                                       result=MissionResult.VERIFY_MISMATCH)

    def download(self, *, progress: ProgressCallback | None = None,
                 mission_type: int = MAV_MISSION_TYPE_MISSION) -> tuple[MissionItem, ...]:
        return self._checked(self.machine.start_download(self.link.clock(), mission_type=mission_type),
                             progress).items

    def clear(self, *, mission_type: int = MAV_MISSION_TYPE_MISSION) -> None:
        self._checked(self.machine.start_clear(self.link.clock(), mission_type=mission_type), None)

    def set_current(self, seq: int) -> None:
        self._checked(self.machine.start_set_current(self.link.clock(), seq), None)

    def write_partial(self, items: Sequence[MissionItem], *, verify: bool = False,
                      mission_type: int = MAV_MISSION_TYPE_MISSION) -> TransferOutcome:
        """Replace items ``items[0].seq .. items[-1].seq`` in place (MISSION_WRITE_PARTIAL_LIST);
        with ``verify`` (or when the final ACK was lost, as :meth:`upload`) read back and compare."""
        outcome = self._checked(self.machine.start_partial_write(self.link.clock(), items,
                                                                 mission_type=mission_type), None)
        if verify or outcome.ack_lost:
            got = self.download(mission_type=mission_type)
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
        items = tuple(mission.items) if isinstance(mission, Mission) else tuple(mission)
        autopilot = mission.autopilot if isinstance(mission, Mission) else self.autopilot()
        plan = plan_replacement(self.on_vehicle, items, current_seq=current_seq, autopilot=autopilot)
        self.last_replace = plan
        if plan.full:
            log.info("replacing the mission: whole upload (%s)", plan.reason)
            return self.upload(mission, progress=progress)
        log.info("replacing the mission: partial writes %s (%s)", list(plan.ranges), plan.reason)
        outcome = None
        for first, last in plan.ranges:
            outcome = self._checked(self.machine.start_partial_write(self.link.clock(), items[first:last + 1]),
                                    progress)
        self.on_vehicle = items
        if outcome is None:  # nothing changed
            return TransferOutcome(operation=Operation.PARTIAL_WRITE, result=MissionResult.ACCEPTED)
        return outcome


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
