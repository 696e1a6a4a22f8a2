"""The built wheel, installed into a fresh virtualenv outside the repository, runs `plan` and
`companion` with the configuration, vehicle profiles and terrain it ships (issue 12).

Cheap by construction: the wheel is built without build isolation (the repo venv's setuptools),
the fresh venv has no pip and gets the *dependencies* through a ``.pth`` line naming the repo
venv's site-packages (a path line in a ``.pth`` file does not run the ``.pth`` files in that
folder, so the repo's editable-install finder is not loaded: ``gdgaco_mav`` can only come from
the wheel), and the commands run from a scratch directory with no PYTHONPATH. The test checks
that it is so (the imported package and its configuration lie inside the fresh venv).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.py", "README.md", "gdgaco_mav", "config")

pytestmark = pytest.mark.slow


def _run(cmd, *, cwd, env, timeout=300, check=True) -> subprocess.CompletedProcess:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if check and out.returncode != 0:
        raise AssertionError(f"{cmd[:3]} exited {out.returncode}:\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}")
    return out


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv bin dir, clean env, scratch dir): the wheel installed into a fresh venv."""
    t0 = time.perf_counter()
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in SOURCES:
        p = REPO / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=ignore)
        else:
            shutil.copy2(p, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GDGACO_CONFIG_DIR", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    dist = root / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist), str(src)],
         cwd=root, env=env)
    (wheel,) = dist.glob("gdgaco_mav-*.whl")
    venv = root / "venv"
    base_python = getattr(sys, "_base_executable", sys.executable)
    _run([base_python, "-m", "venv", "--without-pip", str(venv)], cwd=root, env=env)
    vpy = venv / "bin" / "python"
    site = Path(_run([str(vpy), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     cwd=root, env=env).stdout.strip())
    (site / "repo_venv_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")  # dependencies only
    _run([sys.executable, "-m", "pip", "--python", str(vpy), "install", "--no-deps", "-q", str(wheel)], cwd=root, env=env)
    scratch = root / "run"
    scratch.mkdir()
    print(f"wheel built and installed in {time.perf_counter() - t0:.1f} s")
    return venv / "bin", env, scratch, site


def test_wheel__ships_config_profiles_scenarios_and_terrain_outside_the_repository(installed):
    bin_dir, env, scratch, site = installed
    out = _run([str(bin_dir / "python"), "-c",
                "import gdgaco_mav, gdgaco_mav.config as c; print(gdgaco_mav.__file__); print(c.shipped_dir()); "
                "print(c.vehicle_names()); print(c.scenario_names()); print(c.load_config().traffic.max_altitude_m); "
                "print(c.load_vehicle('copter').source); from gdgaco_mav.sim.scenario import load_scenario; "
                "sc = load_scenario(c.shipped_scenario('taunus_copter_traffic')); "
                "print(all(p.is_file() for p in sc.terrain_files))"], cwd=scratch, env=env).stdout.splitlines()
    pkg, cfg_dir, vehicles, scenarios, max_alt, copter, scenario_terrain_found = out
    assert Path(pkg).is_relative_to(site) and Path(cfg_dir).is_relative_to(site), out
    assert not Path(pkg).is_relative_to(REPO) and Path(copter).is_relative_to(site)
    assert "copter" in vehicles and "ugv" in vehicles and "taunus_copter_traffic" in scenarios
    assert float(max_alt) > 0
    assert scenario_terrain_found == "True"  # its ../../gdgaco_mav/data path holds in site-packages too
    assert (site / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif").is_file()


def test_wheel__plan_on_the_shipped_crop(installed):
    bin_dir, env, scratch, site = installed
    dem = site / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
    out = _run([str(bin_dir / "gdgaco-mav"), "plan", "--dem", str(dem), "--start", "50.20,8.47", "--goal", "50.17,8.54",
                "--vehicle", "copter", "--out", "m.plan", "--report", "m.json"], cwd=scratch, env=env)
    assert (scratch / "m.plan").is_file() and (scratch / "m.json").is_file(), out.stdout


def test_wheel__companion_against_the_fake_autopilot(installed):
    bin_dir, env, scratch, site = installed
    assert "--traffic-source" in _run([str(bin_dir / "gdgaco-mav"), "companion", "--help"], cwd=scratch, env=env).stdout
    dem = site / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
    ap_env = dict(env, PYTHONPATH=str(REPO))  # the fake autopilot is the repo's test peer, not the product
    ap = subprocess.Popen([sys.executable, "-m", "sitl_tests.mock_autopilot", "--listen", "tcp:127.0.0.1:0",
                           "--ekf-delay", "0", "--log-level", "WARNING", "--duration", "120"],
                          cwd=REPO, env=ap_env, stdout=subprocess.PIPE, text=True)
    try:
        m = re.search(r"tcp:([\d.]+):(\d+)", ap.stdout.readline())
        assert m, "the fake autopilot did not start"
        out = _run([str(bin_dir / "gdgaco-mav"), "companion", "--connect", f"tcp:{m.group(1)}:{m.group(2)}",
                    "--dem", str(dem), "--goal", "50.15,8.60", "--vehicle", "copter", "--max-time", "10",
                    "--state-dir", str(scratch / "state"), "--quiet"], cwd=scratch, env=env, check=False, timeout=240)
    finally:
        ap.terminate()
        ap.wait(timeout=10)
    assert out.returncode in (0, 5), out.stderr[-3000:]  # 5: --max-time before DONE (the flight is not the point)
    assert re.search(r"companion: \w+, [1-9]\d* uploads", out.stdout), out.stdout + out.stderr[-2000:]
