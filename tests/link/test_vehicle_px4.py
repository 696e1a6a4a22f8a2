"""PX4 flight modes: custom_mode = main << 16 | sub << 24, DO_SET_MODE with main and sub mode."""

from __future__ import annotations

import pytest

from gdgaco_mav.errors import LinkError
from gdgaco_mav.link.telemetry import mode_name
from gdgaco_mav.link.vehicle import MAV_CMD_DO_SET_MODE, mode_command, mode_table


@pytest.mark.parametrize("name, main, sub", [("AUTO", 4, 4), ("MISSION", 4, 4), ("LOITER", 4, 3), ("RTL", 4, 5),
                                             ("LAND", 4, 6), ("TAKEOFF", 4, 2), ("POSCTL", 3, 0)])
def test_px4_mode_command__main_and_sub_mode_in_param2_and_param3(name, main, sub):
    cmd, params = mode_command("px4", "copter", name)
    assert cmd == MAV_CMD_DO_SET_MODE and params == (1.0, float(main), float(sub))


def test_px4_mode_numbers__are_what_the_heartbeat_reports():
    # pymavlink's PX4 table names the heartbeat's custom_mode: the numbers must be PX4's own
    table = mode_table("px4", "copter")
    assert mode_name(12, 2, 1, table["AUTO"]) == "MISSION"
    assert mode_name(12, 2, 1, table["RTL"]) == "RTL"
    assert mode_name(12, 2, 1, table["POSCTL"]) == "POSCTL"
    assert table["BRAKE"] == table["LOITER"]  # PX4 has no BRAKE: hold position


def test_px4_rover__same_table_unknown_mode_refused():
    assert mode_table("px4", "rover") is mode_table("px4", "copter")
    with pytest.raises(LinkError, match="has no mode 'GUIDED'"):
        mode_command("px4", "rover", "GUIDED")
