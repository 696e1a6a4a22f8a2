"""Planning off the tick: the daemon posts a request, keeps ticking, and polls for the answer.

Like ArduPilot's ``AP_OAPathPlanner``: a request (where the vehicle was, when, the remaining
route, the traffic of that moment) goes to a worker; the daemon's tick polls it and uses an
answer only when it belongs to the request it is still waiting for and is fresh. Telemetry,
heartbeats and threat assessment go on meanwhile.

* :class:`ThreadWorker` — one background thread (the runner's): a new request cancels the one in
  progress through its :class:`~gdgaco_mav.plan.termination.Termination` (the colony stops at its
  next iteration); its answer, when it comes, is dropped as stale.
* :class:`InlineWorker` — the simulation's: the request is computed when posted and answered at
  the next poll, in simulated time, so runs depend on the seed only (no thread, no wall clock).

A job is a callable ``job(termination) -> candidates``; the daemon builds it from its planner.
When the job returns a :class:`LazyCandidates` (the planner's re-plan does), only its best
candidate is built with the answer; a :class:`ThreadWorker` answers with it and with ``more``, the
job that builds the next one, which the daemon posts back to the worker only if it rejects the
first (so the fallback is never built on the daemon's tick, nor at all when the first passes). The
:class:`InlineWorker` hands the lazy sequence itself to the daemon (built as it is iterated, in
simulated time: the same candidates in the same order as an eager list).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gdgaco_mav.plan.termination import Termination

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PlanRequest:
    """What a plan is planned from (each answer carries it back)."""

    id: int
    kind: str  #: "initial" or "replan"
    t_s: float  #: the daemon's clock when asked
    position_xyz_m: np.ndarray = field(repr=False)
    threat_ids: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PlanAnswer:
    request: PlanRequest
    candidates: Sequence[Any]  #: best first; empty: no route (beyond ``more``)
    error: str = ""
    more: "Job | None" = None  #: builds the next candidates (post it with the same request); None: no more


Job = Callable[[Termination], Sequence[Any]]


class LazyCandidates(Sequence):
    """Candidates best first, each built only when asked for: the daemon checks the first, and the
    next (the fallback) is built only if the one before it was rejected.

    ``makers``: callables, best first, each returning a candidate or None (no candidate: skipped).
    Iteration and indexing build what they reach (and keep it); ``len`` builds them all.
    :attr:`ready` is what is built so far, :attr:`pending` whether makers are left, and
    :meth:`rest` the candidates not yet built (for the worker to build off the daemon's tick)."""

    def __init__(self, makers: Iterable[Callable[[], Any]]) -> None:
        self._makers = list(makers)
        self._built: list[Any] = []
        self.error = ""  #: the last maker's failure (it counts as no candidate)

    def _build_next(self) -> bool:
        while self._makers:
            try:
                c = self._makers.pop(0)()
            except Exception as exc:  # a planner failure is "no candidate", never a crash of the loop
                log.exception("building a candidate failed")
                self.error, c = str(exc), None
            if c is not None:
                self._built.append(c)
                return True
        return False

    @property
    def ready(self) -> tuple[Any, ...]:
        return tuple(self._built)

    @property
    def pending(self) -> bool:
        return bool(self._makers)

    def rest(self) -> "LazyCandidates":
        """The candidates not built yet (this sequence's makers move there)."""
        out, self._makers = LazyCandidates(self._makers), []
        return out

    def __iter__(self) -> Iterator[Any]:
        k = 0
        while k < len(self._built) or self._build_next():
            yield self._built[k]
            k += 1

    def __getitem__(self, k):
        if isinstance(k, slice) or k < 0:
            return tuple(self)[k]
        while k >= len(self._built) and self._build_next():
            pass
        return self._built[k]

    def __len__(self) -> int:
        while self._build_next():
            pass
        return len(self._built)

    def __bool__(self) -> bool:
        return bool(self._built) or self._build_next()

    def __repr__(self) -> str:
        return f"LazyCandidates({len(self._built)} built, {len(self._makers)} to build)"


def _answer(request: PlanRequest, got: Any) -> "PlanAnswer":
    """The answer to ``request`` from what its job returned, built in the worker: a lazy sequence
    has its first candidate built here; the rest go into ``more`` (built by the worker on demand)."""
    if isinstance(got, LazyCandidates):
        bool(got)  # the best candidate, built here (off the daemon's tick)
        rest = got.rest() if got.pending else None
        more = None if rest is None else (lambda term: rest)
        return PlanAnswer(request=request, candidates=got.ready, more=more, error="" if got.ready else got.error)
    return PlanAnswer(request=request, candidates=tuple(got))


class InlineWorker:
    """Computes at :meth:`submit`, answers at the next :meth:`poll` (deterministic)."""

    def __init__(self) -> None:
        self._answer: PlanAnswer | None = None
        self.busy = False

    def submit(self, request: PlanRequest, job: Job) -> None:
        try:
            got = job(Termination.never())  # a lazy sequence stays lazy: built as the daemon iterates it
            self._answer = PlanAnswer(request=request,
                                      candidates=got if isinstance(got, LazyCandidates) else tuple(got))
        except Exception as exc:  # a planner failure is an answer ("no route"), never a crash of the loop
            log.exception("planning request %d failed", request.id)
            self._answer = PlanAnswer(request=request, candidates=(), error=str(exc))
        self.busy = True

    def poll(self) -> PlanAnswer | None:
        a, self._answer = self._answer, None
        self.busy = False
        return a

    def cancel(self) -> None:
        self._answer = None
        self.busy = False

    def close(self) -> None:
        self.cancel()


class ThreadWorker:
    """One planning thread; the latest request wins (the previous one is cancelled)."""

    def __init__(self, *, budget_s: float | None = None, clock: Callable[[], float] | None = None) -> None:
        self.budget_s = budget_s
        self.clock = clock
        self._lock = threading.Lock()
        self._answer: PlanAnswer | None = None
        self._term: Termination | None = None
        self._thread: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def submit(self, request: PlanRequest, job: Job) -> None:
        self.cancel()
        if self._thread is not None and self._thread.is_alive():  # cancelled: it stops at its next iteration
            self._thread.join()  # one job at a time on the planner's state
        term = Termination(budget_s=self.budget_s, clock=self.clock) if self.budget_s else Termination()
        self._term = term

        def run() -> None:
            try:
                answer = _answer(request, job(term))
            except Exception as exc:
                log.exception("planning request %d failed", request.id)
                answer = PlanAnswer(request=request, candidates=(), error=str(exc))
            with self._lock:
                if not term.cancelled:
                    self._answer = answer

        self._thread = threading.Thread(target=run, name=f"plan-{request.id}", daemon=True)
        self._thread.start()

    def poll(self) -> PlanAnswer | None:
        with self._lock:
            a, self._answer = self._answer, None
        return a

    def cancel(self) -> None:
        if self._term is not None:
            self._term.cancel()
        with self._lock:
            self._answer = None

    def close(self, timeout_s: float = 5.0) -> None:
        self.cancel()
        if self._thread is not None:
            self._thread.join(timeout_s)
