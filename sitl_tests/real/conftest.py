"""Fixtures of the real-SITL tests: ArduCopter and Rover SITL processes from scratch directories.

Instances (``-I``, TCP 5760 + 10·I ...): copter 0 and 2, rover 1 and 3. Homes on the shipped
Taunus crop, at the DEM's height there (SITL's ground follows ArduPilot's terrain data made from
the same SRTM3 tile). ``--speedup 8``: the product's own timers are wall clock.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from sitl_tests.real.sitl import REPO_ROOT, RealSitl, sitl_missing_reason
from sitl_tests.real.track import Dem

MISSING = sitl_missing_reason()
DEM_PATH = REPO_ROOT / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
SPEEDUP = 8.0
COPTER_HOME = (50.12, 8.52)
ROVER_HOME = (50.11, 8.51)


def real_sitl_marks() -> list:
    return [pytest.mark.real_sitl, pytest.mark.slow,
            pytest.mark.skipif(MISSING is not None, reason=MISSING or "")]


@pytest.fixture(scope="session")
def dem() -> Dem:
    return Dem(DEM_PATH)


def _start(kind: str, instance: int, home: tuple[float, float], dem: Dem, tmp_path_factory) -> RealSitl:
    lat, lon = home
    alt = round(dem.bilinear(lat, lon), 1)
    return RealSitl(kind, instance=instance, home=(lat, lon, alt, 0.0), speedup=SPEEDUP,
                    workdir=tmp_path_factory.mktemp(f"sitl-{kind}-{instance}")).start()


@pytest.fixture(scope="module")
def copter(dem, tmp_path_factory) -> Iterator[RealSitl]:
    s = _start("copter", 0, COPTER_HOME, dem, tmp_path_factory)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def rover(dem, tmp_path_factory) -> Iterator[RealSitl]:
    s = _start("rover", 1, ROVER_HOME, dem, tmp_path_factory)
    yield s
    s.stop()


@pytest.fixture
def fresh_sitl(dem, tmp_path_factory):
    """``fresh_sitl(kind, instance)``: a SITL booted for this test only (a flight leaves the
    vehicle in the air), stopped after it."""
    started: list[RealSitl] = []

    def start(kind: str, instance: int) -> RealSitl:
        s = _start(kind, instance, COPTER_HOME if kind == "copter" else ROVER_HOME, dem, tmp_path_factory)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()
