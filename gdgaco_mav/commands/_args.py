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
