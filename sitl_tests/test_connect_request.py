"""The daemon asks for the autopilot's heartbeat at connect (MAV_CMD_REQUEST_MESSAGE, as MAVSDK
and QGC do) instead of waiting for the next 1 Hz one: against a fake autopilot whose periodic
heartbeat never comes, it still connects, plans and uploads. (Real ArduCopter 4.7 SITL answers
the request with ACCEPTED and a HEARTBEAT within ~5 ms: sitl_tests/test_gcs_view.py.)"""

from __future__ import annotations

import pytest

from gdgaco_mav.cli import main
from sitl_tests.test_companion_service import _companion, _events, _fake

pytestmark = [pytest.mark.sitl, pytest.mark.slow]


def test_daemon_connects_on_the_requested_heartbeat_without_the_periodic_one(tmp_path):
    ap = _fake()
    try:
        ap.call(lambda core: setattr(core, "_last_heartbeat", float("inf")))  # no 1 Hz heartbeat from now on
        main(_companion(ap.url, tmp_path, "--goal", "50.13,8.515", "--max-time", "4"))
        kinds = [e["event"] for e in _events(tmp_path / "events.jsonl")]
        assert "connected" in kinds and "upload" in kinds
        assert ap.received.get("COMMAND_LONG", 0) >= 1
    finally:
        ap.stop()


def test_max_time_bounds_the_wait_for_an_autopilot_that_never_answers(tmp_path):
    """A port that accepts and says nothing: ``--max-time 2`` ends the daemon (exit 5, unfinished)
    instead of retrying the connect for ever (it did: the first heartbeat wait alone was 10 s, then
    back-off without end)."""
    import socket
    import subprocess
    import sys

    from gdgaco_mav.errors import EXIT_UNFINISHED
    from sitl_tests.test_companion_service import DEM, REPO_ROOT

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    try:
        cmd = [sys.executable, "-m", "gdgaco_mav.cli", "companion", "--connect", f"tcp:127.0.0.1:{srv.getsockname()[1]}",
               "--dem", str(DEM), "--goal", "50.13,8.515", "--vehicle", "copter", "--max-time", "2", "--quiet",
               "--events", str(tmp_path / "events.jsonl"), "--state-dir", str(tmp_path / "state")]
        p = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    finally:
        srv.close()
    assert p.returncode == EXIT_UNFINISHED, p.stderr[-500:]
    done = [e for e in _events(tmp_path / "events.jsonl") if e["event"] == "done"]
    assert done and done[-1]["reason"].startswith("max_time")
