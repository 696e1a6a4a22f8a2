"""When a planner stops: an injected, cancellable termination condition (OMPL's PlannerTerminationCondition).

The colony never reads a clock itself. It asks ``termination.reason(iteration)`` after each
iteration; the object answers from what it was given:

* ``cancel()`` (from another thread: the daemon dropping a stale request) → ``"cancelled"``;
* ``budget_s`` measured on an injected ``clock`` (``time.perf_counter`` for an interactive
  ``plan``; none in the simulation, whose runs must not depend on the machine's load) → ``"time"``;
* ``max_iterations`` → ``"iterations"`` (the colony's own ``iterations`` parameter still applies).
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class Termination:
    """A cancellable stop condition; thread-safe ``cancel``."""

    def __init__(self, *, budget_s: float | None = None, clock: Callable[[], float] | None = None,
                 max_iterations: int | None = None) -> None:
        if budget_s is not None and clock is None:
            raise ValueError("a time budget needs a clock")
        if budget_s is not None and not budget_s > 0:
            raise ValueError(f"budget_s: must be > 0, got {budget_s!r}")
        self.budget_s = budget_s
        self.clock = clock
        self.max_iterations = max_iterations
        self._cancelled = threading.Event()
        self._t0 = clock() if clock is not None else 0.0

    @classmethod
    def never(cls) -> "Termination":
        """Only the colony's own iteration/stall criteria stop it (deterministic)."""
        return cls()

    def restart(self) -> "Termination":
        """Start the budget now (a condition built ahead of the run it bounds)."""
        if self.clock is not None:
            self._t0 = self.clock()
        return self

    def cancel(self) -> None:
        self._cancelled.set()

    @property
    def cancelled(self) -> bool:
        return self._cancelled.is_set()

    def reason(self, iteration: int = 0) -> str:
        """Why to stop now ("" to go on)."""
        if self._cancelled.is_set():
            return "cancelled"
        if self.max_iterations is not None and iteration >= self.max_iterations:
            return "iterations"
        if self.budget_s is not None and self.clock is not None and self.clock() - self._t0 >= self.budget_s:
            return "time"
        return ""
