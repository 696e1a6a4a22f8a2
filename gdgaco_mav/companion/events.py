"""The daemon's event record: one JSON object per event, ``t`` (s since start), ``event``, fields.

Everything that emits (the runner, the daemon's policy, the planner wrapper) takes an
:data:`EventSink`: any callable ``sink(event, **fields)``. The default is :func:`null_sink`, so
the policy can emit without knowing whether anyone listens::

    events = EventLog(path="flight.jsonl")          # file + log; listeners get each record
    events.add_listener(lambda rec: print(format_event(rec)))
    daemon.events = events                           # the policy emits threat/action events
    events("threat", track="4B1D00", cid=12.5, tcpa_s=9.0, miss_m=20.0, action="replan")

The vocabulary is fixed (:data:`EVENTS`) and documented in ``docs/events.md``: an unknown name is
a bug (ValueError), so the documentation stays the truth. Values are made JSON-safe (numpy
scalars and arrays → numbers and lists, NaN/inf → null, floats rounded to 6 significant
decimals). Each line is flushed, so ``tail -f`` shows a flight live.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

log = logging.getLogger(__name__)

#: event name → what it records (docs/events.md lists the fields of each)
EVENTS: dict[str, str] = {
    "start": "the daemon started (version, vehicle, dry_run, state_dir)",
    "connected": "a heartbeat from the autopilot (autopilot, vehicle, system, url)",
    "position": "the vehicle's position (lat_deg, lon_deg, alt_amsl_m, rel_alt_m, mode, armed)",
    "intent": "the goal and via points (source: goal | mission)",
    "plan": "a plan was made (planner, kind, status, length_m, energy_j, time_s, plan_time_s, waypoints, route)",
    "check": "a candidate checked before upload (ok, reason)",
    "upload": "a mission transfer finished (reason, result, items, time_s, ack_s, verified, dry_run)",
    "threat": "a track assessed as a threat (track, cid, tcpa_s, miss_m, level, action)",
    "replan": "a re-planned mission is on the vehicle (reason, trigger_to_ack_s, items)",
    "action": "a safe action was commanded (action, reason, result)",
    "hold": "the daemon keeps the current mission (reason)",
    "progress": "the flight's progress (seq, total, distance_to_goal_m, flown_m, battery_pct)",
    "energy_model": "a calibrated energy model (model, params, samples, rms_w, applied)",
    "reconnect": "the link dropped or came back (state, attempt, delay_s, error)",
    "mission_changed": "someone else changed the vehicle's mission (signal, detail); the next upload is whole",
    "done": "the daemon stopped (reason, state, uploads, replans, elapsed_s)",
    "error": "something failed (what, error)",
}


class EventSink(Protocol):
    def __call__(self, event: str, /, **fields: Any) -> Any:
        ...


def null_sink(event: str, /, **fields: Any) -> None:
    """The default sink: emits nothing."""
    return None


def _json_safe(value: Any) -> Any:
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return round(value, 6) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return _json_safe(value.tolist())
    if hasattr(value, "value") and isinstance(getattr(value, "value"), (str, int)):  # enums
        return value.value
    return str(value)


class EventLog:
    """The standard sink: writes each event as one JSON line (``path``), logs it, and hands the
    record to every listener. ``t`` counts from the log's creation on ``clock`` (monotonic)."""

    def __init__(self, path: str | os.PathLike[str] | None = None, *,
                 clock: Callable[[], float] = time.monotonic, log_level: int = logging.INFO) -> None:
        self.clock = clock
        self.t0 = clock()
        self.path = Path(path) if path is not None else None
        self.log_level = log_level
        self._listeners: list[Callable[[dict], None]] = []
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        self._f = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "a", encoding="utf-8")

    def add_listener(self, fn: Callable[[dict], None]) -> None:
        self._listeners.append(fn)

    def __call__(self, event: str, /, **fields: Any) -> dict:
        if event not in EVENTS:
            raise ValueError(f"unknown event {event!r} (known: {', '.join(EVENTS)})")
        rec = {"t": round(self.clock() - self.t0, 3), "event": event}
        rec.update({k: _json_safe(v) for k, v in fields.items()})
        line = json.dumps(rec, separators=(",", ":"))
        with self._lock:
            self.counts[event] = self.counts.get(event, 0) + 1
            if self._f is not None and not self._f.closed:
                self._f.write(line + "\n")
                self._f.flush()
        log.log(self.log_level, "event %s", format_event(rec))
        for fn in list(self._listeners):
            try:
                fn(rec)
            except Exception:  # a listener (GCS text, console) must never stop the daemon
                log.exception("event listener failed on %s", event)
        return rec

    def close(self) -> None:
        with self._lock:
            if self._f is not None:
                self._f.close()

    def __enter__(self) -> "EventLog":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_events(path: str | os.PathLike[str]) -> list[dict]:
    """The records of an events file (a torn last line, from a crash, is skipped)."""
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def _num(v: Any, fmt: str) -> str:
    return "?" if v is None else format(v, fmt)


def format_event(rec: dict) -> str:
    """One line for a person: ``  12.3 s  upload     ok, 9 items in 0.08 s, verified``."""
    e = rec.get("event", "?")
    r = rec
    if e == "connected":
        what = f"{r.get('autopilot')} {r.get('vehicle')} (system {r.get('system')}) on {r.get('url')}"
    elif e == "position":
        what = (f"{_num(r.get('lat_deg'), '.5f')}, {_num(r.get('lon_deg'), '.5f')}, "
                f"{_num(r.get('rel_alt_m'), '.0f')} m above home, {r.get('mode')}")
    elif e == "plan":
        what = (f"{r.get('kind')}: {r.get('status')}, {_num(r.get('length_m'), '.0f')} m, "
                f"{_num((r.get('energy_j') or 0) / 1000.0 if r.get('energy_j') is not None else None, '.1f')} kJ, "
                f"{r.get('waypoints')} waypoints, planned in {_num(r.get('plan_time_s'), '.2f')} s")
    elif e == "upload":
        what = (f"{r.get('reason')}: {r.get('result')}, {r.get('items')} items in {_num(r.get('time_s'), '.2f')} s"
                + (", verified" if r.get("verified") else "") + (" (dry run: not sent)" if r.get("dry_run") else ""))
    elif e == "threat":
        what = (f"{r.get('track')}: C_Id {_num(r.get('cid'), '.1f')}, CPA in {_num(r.get('tcpa_s'), '.0f')} s, "
                f"miss {_num(r.get('miss_m'), '.0f')} m -> {r.get('action')}")
    elif e == "replan":
        what = f"{r.get('reason')}; trigger to ACK {_num(r.get('trigger_to_ack_s'), '.3f')} s"
    elif e == "progress":
        what = (f"item {r.get('seq')}/{r.get('total')}, {_num(r.get('distance_to_goal_m'), '.0f')} m to go, "
                f"battery {_num(r.get('battery_pct'), '.0f')} %")
    elif e == "energy_model":
        what = (f"{r.get('model')} {r.get('params')} from {r.get('samples')} samples (rms {_num(r.get('rms_w'), '.1f')} W)"
                + ("" if r.get("applied") else ", not applied (implausible or not determined by the samples)"))
    elif e == "done":
        what = f"{r.get('reason')}: {r.get('state')}, {r.get('uploads')} uploads, {r.get('replans')} re-plans"
    else:
        skip = {"t", "event"}
        what = ", ".join(f"{k} {v}" for k, v in r.items() if k not in skip and k != "route")
    return f"{_num(r.get('t'), '7.1f')} s  {e:<12} {what}"
