"""geo layer: DEM loading, the local metric frame, the terrain grid, slope and traversability."""

from gdgaco_mav.geo.dem import load_terrain
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.geo.terrain import Terrain

__all__ = ["LocalFrame", "Terrain", "load_terrain"]
