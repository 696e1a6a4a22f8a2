"""Geoid undulation: a constant for the area, or a PROJ vertical grid read through pyproj."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from gdgaco_mav.errors import ConfigError
from gdgaco_mav.geo.geoid import ConstantGeoid, GridGeoid


def gtx(path, *, lat0=49.0, lon0=7.0, step=1.0, rows=4, cols=4):
    """A GTX grid (NOAA/PROJ format: big-endian header, rows south to north) with N = 40 + Δlat + 2 Δlon."""
    vals = np.array([[40 + i * step + 2 * j * step for j in range(cols)] for i in range(rows)], dtype=">f4")
    path.write_bytes(struct.pack(">ddddii", lat0, lon0, step, step, rows, cols) + vals.tobytes())
    return path


def test_grid__bilinear_undulation_inside_none_outside(tmp_path):
    g = GridGeoid(gtx(tmp_path / "n.gtx"))
    assert g.undulation_at(50.5, 8.5) == pytest.approx(40 + 1.5 + 3.0, abs=1e-4)  # between the four nodes
    assert g.undulation_at(49.0, 7.0) == pytest.approx(40.0, abs=1e-4)
    assert g.undulation_at(0.0, 0.0) is None


def test_grid__missing_or_unreadable_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        GridGeoid(tmp_path / "none.tif")
    bad = tmp_path / "bad.gtx"
    bad.write_text("not a grid")
    with pytest.raises(ConfigError, match="PROJ cannot read it"):
        GridGeoid(bad)


def test_constant():
    assert ConstantGeoid(47.5).undulation_at(1.0, 2.0) == 47.5
    with pytest.raises(ValueError):
        ConstantGeoid(500.0)
