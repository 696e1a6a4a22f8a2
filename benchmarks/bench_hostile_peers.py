"""How long ``upload`` and ``download`` take to give up on each hostile peer, at the DEFAULT link
timing (1.5 s command timeout, 0.25 s item timeout, 5 retries), and what they say.

The peers are ``sitl_tests/hostile_peers.py`` on loopback TCP; the commands run in this process
through ``gdgaco_mav.cli.main`` (a 5-item ArduPilot mission). Prints one row per peer and command
(never asserted): exit code, seconds, the error line; and the deadline the rule allows.

    .venv/bin/python -m benchmarks.bench_hostile_peers
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path

from gdgaco_mav.cli import main
from gdgaco_mav.config import LinkParams
from gdgaco_mav.mission.files import write_mission
from gdgaco_mav.mission.items import MissionItem
from gdgaco_mav.mission.mission import Mission
from sitl_tests.hostile_peers import BEHAVIOURS, HOME, HostilePeer


def _mission(tmp: Path) -> Path:
    items = [MissionItem(seq=0, frame=0, command=16, x=HOME.x, y=HOME.y, z=HOME.z)]
    items += [MissionItem(seq=i, frame=3, command=16, x=HOME.x + 1000 * i, y=HOME.y, z=30.0) for i in range(1, 5)]
    return write_mission(tmp / "m.plan", Mission(items=tuple(items), autopilot="ardupilot", vehicle_type=2,
                                                 home_lat_deg=HOME.lat_deg, home_lon_deg=HOME.lon_deg,
                                                 home_alt_amsl_m=HOME.z))


def run() -> None:
    p = LinkParams()
    deadline = (p.retries + 1) * (p.transfer_timeout_s + 5 * p.item_timeout_s)
    print(f"default link timing: timeout {p.transfer_timeout_s} s, item {p.item_timeout_s} s, retries {p.retries}; "
          f"total deadline of a 5-item transfer {deadline:.1f} s (+ the heartbeat wait)")
    print(f"{'peer':<20} {'command':<9} {'exit':>4} {'seconds':>8}  line")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        src = _mission(tmp)
        for name in sorted(BEHAVIOURS):
            for command in ("upload", "download"):
                args = ([command, "--connect", "URL", str(src)] if command == "upload"
                        else [command, "--connect", "URL", "--out", str(tmp / f"{name}.plan")])
                err = io.StringIO()
                with HostilePeer(name) as peer, contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    args[2] = peer.url
                    t0 = time.monotonic()
                    code = main(args + ["--timeout", "5"])
                    took = time.monotonic() - t0
                line = next((ln for ln in err.getvalue().splitlines() if "error:" in ln), "")
                print(f"{name:<20} {command:<9} {code:>4} {took:>8.2f}  {line[:150]}", flush=True)


if __name__ == "__main__":
    sys.exit(run())
