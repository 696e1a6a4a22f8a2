"""geo layer: DEM loading, the local metric frame, the terrain grid, slope and traversability."""

from gdgaco_mav.geo.dem import Mosaic, load_terrain, read_mosaic
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.geo.terrain import Terrain

__all__ = ["LocalFrame", "Mosaic", "Terrain", "load_terrain", "read_mosaic"]
