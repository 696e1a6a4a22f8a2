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

A job is a callable ``job(termination) -> answer``; the daemon builds it from its planner.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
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
    candidates: tuple[Any, ...]  #: best first; empty: no route
    error: str = ""


Job = Callable[[Termination], tuple[Any, ...]]


class InlineWorker:
    """Computes at :meth:`submit`, answers at the next :meth:`poll` (deterministic)."""

    def __init__(self) -> None:
        self._answer: PlanAnswer | None = None
        self.busy = False

    def submit(self, request: PlanRequest, job: Job) -> None:
        try:
            self._answer = PlanAnswer(request=request, candidates=tuple(job(Termination.never())))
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
                answer = PlanAnswer(request=request, candidates=tuple(job(term)))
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
