"""Service pieces: one daemon per vehicle (lock), state directory, clean stop on signals, back-off."""

from __future__ import annotations

import os
import signal

import pytest

from gdgaco_mav.companion.service import Backoff, ServiceError, StateDir, StopFlag, VehicleLock, default_state_dir


def test_vehicle_lock__a_second_daemon_for_the_same_vehicle_is_refused_with_the_first_pid(tmp_path):
    with VehicleLock(tmp_path, 1):
        with pytest.raises(ServiceError, match=f"another daemon drives this vehicle .*pid {os.getpid()}"):
            VehicleLock(tmp_path, 1).acquire()
        VehicleLock(tmp_path, 2).acquire().release()  # another vehicle is fine
    VehicleLock(tmp_path, 1).acquire().release()  # released with the first


def test_vehicle_lock__held_across_processes(tmp_path):
    import subprocess
    import sys

    code = ("import sys; from gdgaco_mav.companion.service import VehicleLock, ServiceError\n"
            f"try:\n    VehicleLock({str(tmp_path)!r}, 7).acquire()\nexcept ServiceError:\n    sys.exit(3)\n")
    with VehicleLock(tmp_path, 7):
        assert subprocess.run([sys.executable, "-c", code]).returncode == 3
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_state_dir__json_round_trip_and_unreadable_files_ignored(tmp_path):
    st = StateDir(tmp_path / "state")
    st.save_json("energy_model.json", {"vehicle": "copter", "params": {"hover_power_w": 181.5}})
    assert st.load_json("energy_model.json")["params"]["hover_power_w"] == 181.5
    assert st.load_json("missing.json") is None
    (st.path / "bad.json").write_text("{not json")
    assert st.load_json("bad.json") is None
    assert st.signing_timestamp_file.parent == st.path


def test_state_dir__not_writable_is_a_service_error(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        if os.access(d, os.W_OK):  # running as root
            pytest.skip("directory permissions are not enforced for this user")
        with pytest.raises(ServiceError, match="not writable"):
            StateDir(d)
    finally:
        d.chmod(0o700)


def test_default_state_dir__systemd_state_directory_then_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("GDGACO_STATE_DIR", raising=False)
    monkeypatch.setenv("STATE_DIRECTORY", "/var/lib/gdgaco-mav")
    assert str(default_state_dir()) == "/var/lib/gdgaco-mav"
    monkeypatch.delenv("STATE_DIRECTORY")
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    assert default_state_dir() == tmp_path / "gdgaco-mav"


def test_stop_flag__sigterm_sets_the_flag_instead_of_raising():
    stop = StopFlag().install()
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.wait(2.0) and stop.is_set and stop.reason == "SIGTERM"
    finally:
        stop.restore()


def test_stop_flag__a_second_sigint_interrupts_at_once():
    stop = StopFlag().install()
    try:
        os.kill(os.getpid(), signal.SIGINT)
        stop.wait(2.0)
        assert stop.reason == "SIGINT"
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            stop.wait(2.0)
    finally:
        stop.restore()


def test_backoff__doubles_up_to_the_maximum_and_resets():
    b = Backoff(0.5, 4.0)
    assert [b.next_delay() for _ in range(6)] == [0.5, 1.0, 2.0, 4.0, 4.0, 4.0]
    b.reset()
    assert b.next_delay() == 0.5
