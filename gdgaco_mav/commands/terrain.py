"""``gdgaco-mav terrain``: load DEM file(s) onto the local grid and summarise (and plot) them."""

from __future__ import annotations

import argparse
import json


from gdgaco_mav.commands._args import bounds, positive


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "terrain", help="load DEM tiles onto the local metric grid and summarise them",
        description="Load SRTM .hgt(.zip/.gz) tiles or GeoTIFF DEMs, mosaic, fill voids, reproject "
                    "to a local metric grid and print its summary.")
    p.add_argument("files", nargs="+", metavar="FILE", help="DEM file(s): .hgt, .hgt.zip, .hgt.gz, GeoTIFF")
    p.add_argument("--bounds", type=bounds, metavar="W,S,E,N", help="area of interest in degrees")
    p.add_argument("--resolution", type=positive("metres"), metavar="M", help="grid spacing in metres (default native)")
    p.add_argument("--vehicle", default="ugv", help="vehicle profile for the slope band (ugv, copter or a .toml)")
    p.add_argument("--plot", metavar="OUT.png", help="write a hillshade with non-traversable cells overlaid")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    return p


def summary(terrain, traversable) -> dict:
    """The summary printed by the command (also what ``--json`` emits)."""
    z = terrain.elevation_m
    return {
        "shape": list(terrain.shape),
        "resolution_m": round(float(terrain.resolution_m), 3),
        "crs": terrain.frame.crs.srs,
        "bounds_wgs84": [round(v, 6) for v in terrain.bounds_wgs84],
        "elevation_min_m": round(float(z.min()), 2),
        "elevation_max_m": round(float(z.max()), 2),
        "voids_filled": int(terrain.voids_filled),
        "traversable_fraction": round(float(traversable.mean()), 4),
        "origin_lat_lon_deg": [terrain.frame.origin_lat_deg, terrain.frame.origin_lon_deg],
        "sources": list(terrain.sources),
    }


def run(args: argparse.Namespace) -> int:
    from gdgaco_mav.config import load_vehicle
    from gdgaco_mav.geo.dem import load_terrain
    from gdgaco_mav.geo.slope import traversable_mask

    profile = load_vehicle(args.vehicle)  # fail on a bad vehicle before reading any tile
    if args.plot:  # and on an output name that cannot be written
        from gdgaco_mav.errors import UsageError
        from gdgaco_mav.fileio import check_output_path

        check_output_path(args.plot, error=UsageError, what="--plot", suffixes=(".png",))
    terrain = load_terrain(args.files, bounds_wgs84=args.bounds, resolution_m=args.resolution)
    ok = traversable_mask(terrain, profile.vehicle)
    info = summary(terrain, ok)
    if args.plot:
        from gdgaco_mav.commands.plotting import plot_terrain

        v = profile.vehicle
        title = (f"{', '.join(info['sources'])}\n{terrain.shape[0]}x{terrain.shape[1]} cells at "
                 f"{terrain.resolution_m:.1f} m; {v.name}: slope band {v.min_slope_deg:g}..{v.max_slope_deg:g} deg")
        out = plot_terrain(terrain, ~ok, args.plot, title=title,
                           blocked_label=f"outside {v.name} slope band")
        info["plot"] = str(out)
    if args.json:
        print(json.dumps(info))
        return 0
    w, s, e, n = info["bounds_wgs84"]
    print(f"shape               {info['shape'][0]} rows x {info['shape'][1]} cols")
    print(f"resolution_m        {info['resolution_m']}")
    print(f"crs                 {info['crs']}")
    print(f"bounds_wgs84        W {w} S {s} E {e} N {n}")
    print(f"elevation_m         {info['elevation_min_m']} .. {info['elevation_max_m']}")
    print(f"voids_filled        {info['voids_filled']}")
    print(f"traversable         {info['traversable_fraction']:.1%} ({profile.vehicle.name}, slope "
          f"{profile.vehicle.min_slope_deg:g}..{profile.vehicle.max_slope_deg:g} deg)")
    if args.plot:
        print(f"plot                {info['plot']}")
    return 0
