"""Every error gdgaco-mav raises on purpose, under one root, and the one rule for exit codes.

Each class also derives from the builtin exception that fits, so callers that
only know Python's own hierarchy (``OSError``, ``ValueError``) still catch them.
:func:`user_message` is the one place that turns an exception into the single line a user
sees and the process exit code; ``gdgaco_mav.cli.main`` uses it for every command:

=====  ===========================================================================
code   meaning (the same for every command)
=====  ===========================================================================
0      done
1      a bug: an exception that is not a :class:`GdgacoError` (one line; ``-v`` shows the traceback)
2      bad input: an argument, a file, a configuration, a request the planner refuses
       (start equal to goal, start on an obstacle) -- nothing was attempted
3      no path: the input is valid but no (safe) route exists or was found
4      the link or a mission transfer failed (peer silent, refused, bad data from the vehicle)
130    interrupted (Ctrl-C);  141  the output pipe was closed
=====  ===========================================================================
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


#: exit code of an unexpected exception (a bug)
EXIT_BUG = 1
#: exit code of a daemon that stopped (``--max-time``) with its mission on the vehicle not yet DONE:
#: nothing failed, the job is unfinished
EXIT_UNFINISHED = 5


def user_message(exc: BaseException, command: str) -> tuple[str, int]:
    """The one line (without newline) and the exit code for ``exc`` raised by ``command``.

    ``""`` as the line means print nothing (a closed output pipe).
    """
    prefix = f"gdgaco-mav {command}"
    if isinstance(exc, GdgacoError):
        text = " ".join(str(exc).split()) or type(exc).__name__  # one line, whatever the message held
        return f"{prefix}: error: {text}", exc.exit_code
    if isinstance(exc, KeyboardInterrupt):
        return f"{prefix}: interrupted", 130
    if isinstance(exc, BrokenPipeError):
        return "", 141
    if isinstance(exc, MemoryError):
        return f"{prefix}: error: out of memory (a size in the input or the configuration is too large)", 2
    text = " ".join(str(exc).split())[:200]
    return (f"{prefix}: internal error: {type(exc).__name__}{': ' + text if text else ''} "
            f"(a bug: please report it; -v shows the traceback)"), EXIT_BUG
