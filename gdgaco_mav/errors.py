"""Every error gdgaco-mav raises on purpose, under one root.

Each class also derives from the builtin exception that fits, so callers that
only know Python's own hierarchy (``OSError``, ``ValueError``) still catch them.
The CLI turns any :class:`GdgacoError` into one line on stderr and the class's
``exit_code`` (2 for bad input, 3 for "no path", 4 for a failed link or
transfer); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class GdgacoError(Exception):
    """Root of all gdgaco-mav errors. ``str(err)`` is the one line shown to users."""

    exit_code: int = 2


# --- input, configuration ---------------------------------------------------------------
class UsageError(GdgacoError, ValueError):
    """A command-line argument is malformed (names the argument)."""


class ConfigError(GdgacoError, ValueError):
    """A configuration or profile file is invalid (names the file, the key, the problem)."""


# --- terrain (geo) ------------------------------------------------------------------------
class TerrainError(GdgacoError):
    """Base of terrain problems."""


class TerrainFileError(TerrainError, OSError):
    """A DEM file is missing, unreadable, truncated, wrongly sized or not georeferenced."""


class TerrainBoundsError(TerrainError, ValueError):
    """The requested area does not lie inside the given tiles."""


class AllVoidError(TerrainError, ValueError):
    """The requested area holds no valid elevation at all."""


# --- planning -----------------------------------------------------------------------------
class PlanningError(GdgacoError):
    """Base of planning problems."""


class InvalidProblemError(PlanningError, ValueError):
    """A planning problem or its parameters are invalid (start outside the grid, zero ants...)."""


class NoPathError(PlanningError):
    """No path exists or none was found; ``reason`` says which (a PlanStatus-like string)."""

    exit_code = 3

    def __init__(self, message: str, *, reason: str = "no_path") -> None:
        super().__init__(message)
        self.reason = reason


# --- world, scenarios, obstacles --------------------------------------------------------
class WorldFileError(GdgacoError, ValueError):
    """An obstacle or scenario file is invalid (names the file, line and key)."""


# --- missions -----------------------------------------------------------------------------
class MissionError(GdgacoError):
    """Base of mission problems."""


class MissionFileError(MissionError, OSError):
    """A mission file cannot be read or written (names the file and the problem)."""


class MissionValidationError(MissionError, ValueError):
    """A mission failed its own checks (terrain clearance, geofence, item limits...)."""


# --- MAVLink link -------------------------------------------------------------------------
class LinkError(GdgacoError, ConnectionError):
    """The MAVLink connection failed or the peer did not answer."""

    exit_code = 4


class TrafficDecodeError(GdgacoError, ValueError):
    """A traffic message (ADSB_VEHICLE, OPEN_DRONE_ID_LOCATION) holds values no sender can mean
    (latitude 149°, a non-finite altitude...): dropped and counted, never a track."""


class MissionTransferError(LinkError):
    """A mission transfer failed; ``result`` is the MAV_MISSION_RESULT-based enum member."""

    def __init__(self, message: str, *, result: object) -> None:
        super().__init__(message)
        self.result = result
