"""The event record: one JSON object per line with t and event, a fixed vocabulary, JSON-safe values."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gdgaco_mav.companion.events import EVENTS, EventLog, format_event, null_sink, read_events


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_event_log__writes_one_json_line_per_event_with_time_since_start(tmp_path):
    clock = FakeClock()
    path = tmp_path / "ev" / "flight.jsonl"
    with EventLog(path, clock=clock) as ev:
        clock.t = 101.5
        ev("connected", autopilot="ardupilot", vehicle=2, system=1, url="tcp:x:1")
        clock.t = 103.25
        ev("upload", reason="initial", result="ok", items=np.int64(7), time_s=np.float32(0.125), verified=True)
    lines = path.read_text().splitlines()
    assert len(lines) == 2
    recs = [json.loads(line) for line in lines]
    assert recs[0] == {"t": 1.5, "event": "connected", "autopilot": "ardupilot", "vehicle": 2, "system": 1,
                       "url": "tcp:x:1"}
    assert recs[1]["t"] == 3.25 and recs[1]["items"] == 7 and recs[1]["time_s"] == 0.125
    assert read_events(path) == recs


def test_event_log__refuses_an_undocumented_event_name():
    with pytest.raises(ValueError, match="unknown event 'uploaded'"):
        EventLog()("uploaded", result="ok")


def test_event_log__non_finite_numbers_and_arrays_become_json():
    rec = EventLog()("plan", length_m=math.nan, energy_j=math.inf, route=np.array([[50.1, 8.5], [50.2, 8.6]]))
    assert rec["length_m"] is None and rec["energy_j"] is None
    assert rec["route"] == [[50.1, 8.5], [50.2, 8.6]]
    json.dumps(rec, allow_nan=False)


def test_event_log__a_failing_listener_does_not_stop_the_others():
    ev = EventLog()
    seen = []
    ev.add_listener(lambda rec: 1 / 0)
    ev.add_listener(seen.append)
    ev("done", reason="test", state="done", uploads=1, replans=0)
    assert [r["event"] for r in seen] == ["done"]
    assert ev.counts == {"done": 1}


def test_read_events__skips_a_torn_last_line(tmp_path):
    p = tmp_path / "e.jsonl"
    p.write_text('{"t": 0.0, "event": "start"}\n{"t": 1.0, "ev')
    assert read_events(p) == [{"t": 0.0, "event": "start"}]


def test_format_event__one_line_for_every_documented_event():
    for name in EVENTS:
        line = format_event({"t": 12.34, "event": name, "reason": "x", "result": "ok"})
        assert "\n" not in line and name in line and line.lstrip().startswith("12.3 s")


def test_null_sink__accepts_anything():
    assert null_sink("threat", track="ABC", cid=1.0) is None
