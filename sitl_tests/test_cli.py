"""``python -m sitl_tests.mock_autopilot`` as a process: it listens, flies and writes the truth file."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest

from sitl_tests.conftest import COPTER_SCENARIO, REPO_ROOT
from sitl_tests.gcs import RawGcs
from sitl_tests.mock_faults import FaultConfig

pytestmark = pytest.mark.sitl


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli__listens_on_tcp_with_a_scenario_and_writes_truth(tmp_path):
    port = _free_port()
    truth = tmp_path / "truth.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_tests.mock_autopilot", "--listen", f"tcp:127.0.0.1:{port}",
         "--scenario", str(COPTER_SCENARIO), "--speedup", "10", "--truth", str(truth),
         "--ekf-delay", "0.2", "--duration", "20", "--log-level", "WARNING"],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert f"tcp:127.0.0.1:{port}" in line
        with RawGcs(f"tcp:127.0.0.1:{port}") as gcs:
            hb = gcs.wait_heartbeat(timeout_s=5)
            assert hb is not None and hb.type == 2  # the scenario's copter
            gcs.request_streams({246: 1.0})
            assert gcs.expect("ADSB_VEHICLE", timeout_s=3) is not None
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and not (truth.exists() and truth.stat().st_size > 0):
            time.sleep(0.1)
        assert truth.read_text().count("\n") >= 1
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_cli__bad_listen_url_is_a_usage_error():
    proc = subprocess.run([sys.executable, "-m", "sitl_tests.mock_autopilot", "--listen", "serial:/dev/x"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--listen" in proc.stderr


def test_faults__spec_parses_from_the_command_line_form():
    f = FaultConfig.parse("drop_rx=0.2,drop_tx=0.1,nack=3:2+5,interferer=1,seed=9,delay_tx_s=0.05")
    assert (f.drop_rx, f.drop_tx, f.nack, f.interferer, f.seed, f.delay_tx_s) == \
        (0.2, 0.1, ((3, 2), (5, 1)), True, 9, 0.05)
    with pytest.raises(ValueError, match="unknown fault"):
        FaultConfig.parse("explode=1")
    with pytest.raises(ValueError, match="probability"):
        FaultConfig.parse("drop_rx=1.5")
