"""Fixtures of the fake-autopilot tests: a running autopilot on a free loopback port."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_tests.mock_autopilot import MockAutopilot

REPO_ROOT = Path(__file__).resolve().parents[1]
COPTER_SCENARIO = REPO_ROOT / "config" / "scenarios" / "taunus_copter_traffic.toml"


@pytest.fixture(autouse=True)
def _companion_state_dir(tmp_path_factory, monkeypatch):
    """Each test's companion daemon gets its own state directory (lock, last mission, energy
    model): tests of several sessions at once must not share ~/.local/state/gdgaco-mav."""
    monkeypatch.setenv("GDGACO_STATE_DIR", str(tmp_path_factory.mktemp("companion-state")))


@pytest.fixture
def start_autopilot():
    """``start_autopilot(**kw)`` → a started :class:`MockAutopilot` (stopped after the test)."""
    started: list[MockAutopilot] = []

    def start(scenario: str | Path | None = None, **kw) -> MockAutopilot:
        kw.setdefault("ekf_delay_s", 0.3)
        ap = MockAutopilot.from_scenario(scenario, **kw).start()
        started.append(ap)
        return ap

    yield start
    for ap in started:
        ap.stop()
