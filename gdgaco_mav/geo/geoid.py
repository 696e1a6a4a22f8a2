"""Geoid undulation N (height of the geoid above the WGS84 ellipsoid): AMSL height = h_ellipsoid − N.

Two sources, both chosen by the operator (no geoid model is installable from PyPI without a
download at run time; PROJ's own grids are files of 2–80 MB from PROJ-data):

* :class:`ConstantGeoid` — one undulation for the operating area (EGM2008 ≈ 47.5 m near
  Frankfurt; it changes by ~1–3 m per 100 km in Europe);
* :class:`GridGeoid` — a PROJ vertical grid file (GeoTIFF or GTX, e.g. ``us_nga_egm96_15.tif``
  or ``us_nga_egm08_25.tif`` installed with ``projsync --file ...``), read by PROJ's
  ``vgridshift`` through pyproj, bilinear; outside the grid: ``None``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pyproj

from gdgaco_mav.errors import ConfigError


@dataclass(frozen=True, slots=True)
class ConstantGeoid:
    undulation_m: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.undulation_m) and abs(self.undulation_m) <= 120):
            raise ValueError(f"geoid undulation {self.undulation_m}: the geoid lies within -110..+90 m")

    def undulation_at(self, lat_deg: float, lon_deg: float) -> float | None:
        return self.undulation_m


class GridGeoid:
    """N from a PROJ vertical grid (``+proj=vgridshift``), one transformer built once."""

    def __init__(self, path: str | Path) -> None:
        p = Path(path).expanduser()
        if not p.is_file():
            raise ConfigError(f"geoid grid {p}: no such file")
        self.path = p
        pipeline = ("+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
                    f"+step +proj=vgridshift +grids={p} +multiplier=-1 "
                    "+step +proj=unitconvert +xy_in=rad +xy_out=deg")
        try:
            self._t = pyproj.Transformer.from_pipeline(pipeline)
            self._t.transform(0.0, 0.0, 0.0)  # PROJ opens the grid lazily: fail here, not in flight
        except pyproj.exceptions.ProjError as exc:
            raise ConfigError(f"geoid grid {p}: PROJ cannot read it ({exc})") from None

    def undulation_at(self, lat_deg: float, lon_deg: float) -> float | None:
        """N at the point (m), ``None`` outside the grid."""
        _, _, h = self._t.transform(lon_deg, lat_deg, 0.0)
        n = -float(h)
        return n if math.isfinite(n) and abs(n) <= 120 else None
