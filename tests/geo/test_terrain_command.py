"""``gdgaco-mav terrain``: summary, --json keys, --plot, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from gdgaco_mav.cli import main

SAMPLE = "taunus_srtm3_N50E008_crop.tif"
KEYS = {"shape", "resolution_m", "crs", "bounds_wgs84", "elevation_min_m", "elevation_max_m",
        "voids_filled", "traversable_fraction"}


def test_terrain__json_has_the_documented_keys(sample_dir, capsys):
    assert main(["terrain", str(sample_dir / SAMPLE), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert KEYS <= info.keys()
    assert info["shape"] == [239, 153]
    assert info["resolution_m"] == pytest.approx(92.7, abs=0.1)
    assert "+proj=aeqd" in info["crs"]
    w, s, e, n = info["bounds_wgs84"]
    assert 8.44 < w < e < 8.66 and 50.03 < s < n < 50.24
    assert info["elevation_min_m"] < info["elevation_max_m"]
    assert info["voids_filled"] > 0
    assert 0.9 < info["traversable_fraction"] < 1.0


def test_terrain__bounds_resolution_and_vehicle(sample_dir, capsys):
    assert main(["terrain", str(sample_dir / SAMPLE), "--bounds", "8.5,50.1,8.6,50.2",
                 "--resolution", "200", "--vehicle", "copter", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["resolution_m"] == 200.0
    assert info["traversable_fraction"] == 1.0


def test_terrain__text_summary(sample_dir, capsys):
    assert main(["terrain", str(sample_dir / SAMPLE)]) == 0
    out = capsys.readouterr().out
    for word in ("shape", "resolution_m", "crs", "bounds_wgs84", "elevation_m", "voids_filled", "traversable"):
        assert word in out


def test_terrain__plot_writes_a_png_atomically(sample_dir, tmp_path, capsys):
    out = tmp_path / "t.png"
    assert main(["terrain", str(sample_dir / SAMPLE), "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["t.png"]  # no temp file left behind


def test_terrain__plot_into_missing_directory_is_exit_2(sample_dir, tmp_path, capsys):
    assert main(["terrain", str(sample_dir / SAMPLE), "--plot", str(tmp_path / "no" / "t.png")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("make,needle", [
    (lambda d: d / "missing.hgt", "missing.hgt: no such file"),
    (lambda d: (d / "N50E008.hgt").write_bytes(b"\0" * 999) and d / "N50E008.hgt", "999 bytes"),
    (lambda d: (d / "bad.tif").write_bytes(b"II*\0garbage") and d / "bad.tif", "bad.tif: not a readable raster"),
])
def test_terrain__bad_file_is_one_line_exit_2(tmp_path, capsys, make, needle):
    path = make(tmp_path)
    assert main(["terrain", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_terrain__bounds_outside_and_unknown_vehicle_are_exit_2(sample_dir, capsys):
    assert main(["terrain", str(sample_dir / SAMPLE), "--bounds", "9,50,9.5,50.5"]) == 2
    assert "outside the tiles" in capsys.readouterr().err
    assert main(["terrain", str(sample_dir / SAMPLE), "--vehicle", "boat"]) == 2
    assert "unknown vehicle" in capsys.readouterr().err


def test_terrain__malformed_argument_is_exit_2(sample_dir, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["terrain", str(sample_dir / SAMPLE), "--bounds", "1,2,3"])
    assert exc.value.code == 2
    assert "--bounds" in capsys.readouterr().err


def test_terrain__console_process_prints_no_traceback(tmp_path):
    np.zeros(10, np.int16).tofile(tmp_path / "N00E000.hgt")
    proc = subprocess.run([sys.executable, "-m", "gdgaco_mav.cli", "terrain", str(tmp_path / "N00E000.hgt")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "20 bytes" in proc.stderr
    assert proc.stdout == ""
