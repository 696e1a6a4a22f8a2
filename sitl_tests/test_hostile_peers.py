"""``upload``, ``download`` and ``companion`` against hostile peers (``sitl_tests/hostile_peers.py``).

Every run must end by itself with the documented exit code (0 for the peers that answer
correctly under a flood, 4 for a failed link or transfer) and one clear error line; never a
traceback, never a hang, never a file from a failed download. The link timing is shortened by a
config ([link] 0.3 s / 0.05 s / 2 retries) so the suite stays quick; the deadline rule is the
same at the defaults (``MissionTransferClient.give_up_s``). A watchdog (tests/fuzz/formats.py)
fails a run that does not end within 60 s: that is a hang detector, not a speed test.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from gdgaco_mav.cli import main
from gdgaco_mav.mission.files import read_mission, write_mission
from gdgaco_mav.mission.items import MissionItem
from gdgaco_mav.mission.mission import Mission
from sitl_tests.conftest import REPO_ROOT
from sitl_tests.hostile_peers import BEHAVIOURS, HOME, HostilePeer
from tests.fuzz.formats import watchdog

pytestmark = pytest.mark.sitl

FAST_LINK = "[link]\ntransfer_timeout_s = 0.3\nitem_timeout_s = 0.05\nretries = 2\n"
#: peers that answer the mission protocol correctly (under a flood; bad items only in downloads)
UPLOAD_OK = {"floods_traffic", "sends_bad_items"}
DOWNLOAD_OK = {"floods_traffic"}


@pytest.fixture
def config(tmp_path):
    p = tmp_path / "fast.toml"
    p.write_text(FAST_LINK)
    return p


def _mission_file(tmp_path):
    items = [MissionItem(seq=0, frame=0, command=16, x=HOME.x, y=HOME.y, z=HOME.z)]
    items += [MissionItem(seq=i, frame=3, command=16, x=HOME.x + 1000 * i, y=HOME.y + 700 * i, z=30.0)
              for i in range(1, 5)]
    m = Mission(items=tuple(items), autopilot="ardupilot", vehicle_type=2, home_lat_deg=HOME.lat_deg,
                home_lon_deg=HOME.lon_deg, home_alt_amsl_m=HOME.z)
    return write_mission(tmp_path / "m.plan", m)


def _one_error_line(err: str, command: str) -> str:
    assert "Traceback" not in err and "internal error" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith(f"gdgaco-mav {command}:")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("behaviour", sorted(BEHAVIOURS))
def test_upload__against_a_hostile_peer_ends_with_one_line_and_the_documented_code(behaviour, tmp_path, config,
                                                                                  capsys):
    src = _mission_file(tmp_path)
    with HostilePeer(behaviour) as peer, watchdog(60):
        code = main(["upload", "--connect", peer.url, str(src), "--config", str(config), "--timeout", "3"])
    err = capsys.readouterr().err
    if behaviour in UPLOAD_OK:
        assert code == 0, err
    else:
        assert code == 4, err
        assert "error: mission upload failed" in _one_error_line(err, "upload")


@pytest.mark.parametrize("behaviour", sorted(BEHAVIOURS))
def test_download__against_a_hostile_peer_ends_with_one_line_and_leaves_no_file(behaviour, tmp_path, config,
                                                                               capsys):
    out = tmp_path / "back.plan"
    with HostilePeer(behaviour) as peer, watchdog(60):
        code = main(["download", "--connect", peer.url, "--out", str(out), "--config", str(config),
                     "--timeout", "3"])
    err = capsys.readouterr().err
    if behaviour in DOWNLOAD_OK:
        assert code == 0, err
        assert read_mission(out).items  # what was saved reads back
    else:
        assert code == 4, err
        assert "error: mission download failed" in _one_error_line(err, "download")
        assert not out.exists() and not list(tmp_path.glob(".back.plan*"))


_SUMMARY = re.compile(r"companion: \w+, (\d+) uploads \(.*?, (\d+) failed uploads\)")


@pytest.mark.slow
def test_companion__against_every_hostile_peer_uploads_or_fails_and_stops_by_itself(tmp_path, config):
    """One daemon per peer, all at once: each plans (a coarse grid, so it gets to the upload in a
    few seconds even with eight at once), then uploads to its peer: verified where the peer
    answers correctly (under the flood), failed and retried for the others (a peer whose read-back
    holds bad items fails the verification); each stops by itself at --max-time, no traceback."""
    dem = REPO_ROOT / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
    peers = {name: HostilePeer(name).__enter__() for name in sorted(BEHAVIOURS)}
    procs = {}
    try:
        for name, peer in peers.items():
            procs[name] = subprocess.Popen(
                [sys.executable, "-c", "import sys; from gdgaco_mav.cli import main; sys.exit(main())",
                 "companion", "--connect", peer.url, "--dem", str(dem), "--goal", "50.15,8.60",
                 "--vehicle", "copter", "--resolution", "400", "--margin", "500", "--config", str(config),
                 "--timeout", "3", "--max-time", "60", "--quiet", "--state-dir", str(tmp_path / f"state-{name}")],
                cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        results = {name: (p.communicate(timeout=180), p.returncode) for name, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        for peer in peers.values():
            peer.__exit__(None, None, None)
    for name, ((out, err), code) in results.items():
        # 0/2/3/4 as documented; 5 is the daemon's "stopped at --max-time before DONE"; 1 would be a bug
        # (docs/hardening.md)
        assert code in (0, 2, 3, 4, 5), f"{name}: exit {code}\n{err[-2000:]}"
        assert "Traceback" not in err and "internal error" not in err, f"{name}:\n{err[-2000:]}"
        m = _SUMMARY.search(out)
        assert m, f"{name}: no summary line\n{out[-1000:]}\n{err[-1000:]}"
        uploads, failed = int(m.group(1)), int(m.group(2))
        if name in DOWNLOAD_OK:  # the daemon verifies every upload by read-back: bad items fail it
            assert uploads >= 1, f"{name}: {m.group(0)}"
        else:
            assert uploads == 0 and failed >= 1, f"{name}: {m.group(0)}"
