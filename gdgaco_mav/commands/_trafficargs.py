"""Traffic options of the commands that watch traffic (``companion``): own ship and altitude datums.

Each option overrides the ``[traffic]`` section of the configuration (docs/link.md, "Traffic").
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from gdgaco_mav.commands._args import icao_address, traffic_source


def add_traffic_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("traffic (override [traffic] of the config; docs/link.md)")
    g.add_argument("--traffic-source", type=traffic_source, action="append", metavar="SYS[:COMP]=REF[+OFFSET]",
                   help="what a traffic source's altitudes really are: REF one of reported, amsl, qnh, pressure, "
                        "wgs84_ellipsoid, home; OFFSET metres added after conversion (ArduPilot SITL's ADS-B "
                        "simulator: 1=home). Repeatable; replaces [[traffic.sources]] of the same SYS[:COMP]")
    g.add_argument("--own-icao", type=icao_address, metavar="HEX",
                   help="the vehicle's own ICAO address: its ADS-B reports are never a threat")
    g.add_argument("--own-remote-id", metavar="ID", help="the vehicle's own Remote ID (UAS id)")
    g.add_argument("--geoid-undulation", type=float, metavar="M",
                   help="geoid height N of the area (EGM96/EGM2008, m): converts Remote ID ellipsoid heights "
                        "(AMSL = h - N); without it they are refused")
    g.add_argument("--geoid-grid", metavar="FILE",
                   help="or a PROJ vertical grid of the geoid (GeoTIFF/GTX, e.g. us_nga_egm96_15.tif)")
    g.add_argument("--qnh", type=float, metavar="HPA", help="local QNH: converts pressure altitudes to AMSL")


def with_traffic_args(cfg: Any, args: argparse.Namespace) -> Any:
    """``cfg`` with ``[traffic]`` overridden by the traffic options given (validated as the config is)."""
    from gdgaco_mav.config import TrafficSourceParams
    from gdgaco_mav.errors import UsageError

    tp = cfg.traffic
    changes: dict[str, Any] = {}
    if getattr(args, "own_icao", None) is not None:
        changes["own_icao"] = args.own_icao
    if getattr(args, "own_remote_id", None):
        changes["own_remote_id"] = args.own_remote_id
    if getattr(args, "geoid_undulation", None) is not None:
        changes["geoid_undulation_m"] = args.geoid_undulation
        changes["geoid_grid"] = ""  # the option replaces a grid of the config
    if getattr(args, "geoid_grid", None):
        changes["geoid_grid"] = args.geoid_grid
        if getattr(args, "geoid_undulation", None) is None:
            changes["geoid_undulation_m"] = None
    if getattr(args, "qnh", None) is not None:
        changes["qnh_hpa"] = args.qnh
    given = getattr(args, "traffic_source", None) or []
    try:
        if given:
            new = [TrafficSourceParams(**d) for d in given]
            keys = {(s.system, s.component) for s in new}
            changes["sources"] = tuple(s for s in tp.sources if (s.system, s.component) not in keys) + tuple(new)
        return dataclasses.replace(cfg, traffic=dataclasses.replace(tp, **changes)) if changes else cfg
    except ValueError as exc:
        raise UsageError(f"traffic options: {exc}") from None
