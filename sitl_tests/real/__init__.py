"""Tests against real ArduPilot SITL (``../shared/sitl``): marker ``real_sitl``, skipped without it."""
