"""Argument types shared by the sub-commands: each turns one token into a value or one clear error.

argparse prints ``gdgaco-mav CMD: error: argument --opt: <message>`` for an
``ArgumentTypeError``, so every message here starts with the token as typed.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _floats(text: str) -> tuple[float, ...] | None:
    try:
        vals = tuple(float(p) for p in text.split(","))
    except ValueError:
        return None
    return vals if all(math.isfinite(v) for v in vals) else None


def latlon(text: str) -> tuple[float, float]:
    """``LAT,LON`` in decimal degrees (southern/western negative)."""
    vals = _floats(text)
    if vals is None or len(vals) != 2:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LAT,LON in decimal degrees (e.g. -33.95,18.88)")
    lat, lon = vals
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text!r}: latitude must be in [-90, 90] and longitude in [-180, 180]")
    return lat, lon


def bounds(text: str) -> tuple[float, float, float, float]:
    """``W,S,E,N`` in decimal degrees."""
    vals = _floats(text)
    if vals is None or len(vals) != 4:
        raise argparse.ArgumentTypeError(f"{text!r}: expected W,S,E,N in degrees (four numbers)")
    return vals  # type: ignore[return-value]


def positive(unit: str = "") -> Callable[[str], float]:
    """A type for a finite number > 0; ``unit`` names it in the message (``"metres"``)."""
    what = f"a positive number of {unit}" if unit else "a positive number"

    def parse(text: str) -> float:
        vals = _floats(text)
        if vals is None or len(vals) != 1 or not vals[0] > 0:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {what}")
        return vals[0]

    parse.__name__ = f"positive_{unit or 'number'}"
    return parse


def integer(minimum: int) -> Callable[[str], int]:
    """A type for a whole number >= ``minimum`` (0: seeds, 1: counts)."""
    what = "a non-negative integer" if minimum == 0 else f"an integer >= {minimum}" if minimum != 1 else "a positive integer"

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = minimum - 1
        if v < minimum:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {what}")
        return v

    parse.__name__ = "integer"
    return parse


TRAFFIC_REFERENCES = ("reported", "amsl", "qnh", "pressure", "wgs84_ellipsoid", "home")


def traffic_source(text: str) -> dict:
    """``SYS[:COMP]=REFERENCE[+-OFFSET]`` (``1=home``, ``1:156=amsl+584``, ``7=reported-12.5``):
    a traffic source's altitude reference and offset in metres, as ``[[traffic.sources]]`` holds them."""
    head, sep, tail = text.partition("=")
    sys_s, _, comp_s = head.partition(":")
    ref, offset = tail, 0.0
    for sign in ("+", "-"):
        if sign in tail:
            ref, _, off = tail.partition(sign)
            vals = _floats(off)
            offset = vals[0] * (1 if sign == "+" else -1) if vals and len(vals) == 1 else math.nan
            break
    try:
        sys_id, comp_id = int(sys_s), int(comp_s or 0)
    except ValueError:
        sys_id = comp_id = -1
    if not sep or not (0 <= sys_id <= 255 and 0 <= comp_id <= 255) or ref not in TRAFFIC_REFERENCES \
            or not math.isfinite(offset):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected SYS[:COMP]=REFERENCE[+OFFSET] with REFERENCE one of {', '.join(TRAFFIC_REFERENCES)} "
            "(e.g. 1=home for ArduPilot SITL's traffic simulator)")
    return dict(system=sys_id, component=comp_id, altitude_reference=ref, altitude_offset_m=offset)


def icao_address(text: str) -> int:
    """A 24-bit ICAO address in hex (``ABC123`` or ``0xABC123``)."""
    try:
        v = int(text, 16)
    except ValueError:
        v = -1
    if not 0 < v <= 0xFFFFFF:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a 24-bit ICAO address in hex (e.g. ABC123)")
    return v
