"""When every upload of a plan fails, the companion says so (not "stopped before a plan")."""

from __future__ import annotations

import pytest

from gdgaco_mav.cli import main
from sitl_tests.conftest import REPO_ROOT
from sitl_tests.mock_faults import FaultConfig

pytestmark = [pytest.mark.sitl, pytest.mark.slow]


def test_companion__every_upload_refused_says_a_plan_was_made_and_its_uploads_failed(start_autopilot, capsys):
    ap = start_autopilot(faults=FaultConfig(nack=((1, 10_000),)))  # item 1 refused, every time
    dem = REPO_ROOT / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
    code = main(["companion", "--connect", ap.url, "--dem", str(dem), "--goal", "50.14,8.56", "--vehicle", "copter",
                 "--margin", "800", "--resolution", "90", "--max-time", "15"])
    err = capsys.readouterr().err
    assert code == 3
    assert "no mission uploaded: a plan was made but all" in err and "uploads of it failed" in err
