"""Vehicle control: mode tables, the item made current after an upload, the start sequence's
commands (a scripted vehicle answering COMMAND_LONG on a fake link and clock)."""

from __future__ import annotations

import pytest

from gdgaco_mav.errors import LinkError
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.telemetry import Telemetry
from gdgaco_mav.link.vehicle import (MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE, MAV_CMD_MISSION_START,
                                     StartTimings, VehicleControl, mode_command, resume_seq, takeoff_seq,
                                     vehicle_kind)
from gdgaco_mav.mission.items import MissionItem


def _item(seq: int, command: int) -> MissionItem:
    return MissionItem(seq=seq, frame=2 if command >= 95 else 3, command=command, x=0, y=0, z=0.0)


COPTER = [_item(0, 16), _item(1, 22), _item(2, 178), _item(3, 16), _item(4, 16), _item(5, 20)]
ROVER = [_item(0, 16), _item(1, 178), _item(2, 16), _item(3, 16)]


def test_mode_command__arducopter_and_rover_numbers():
    assert mode_command("ardupilot", "copter", "guided") == (MAV_CMD_DO_SET_MODE, (1.0, 4.0))
    assert [mode_command("ardupilot", "copter", n)[1][1] for n in ("AUTO", "BRAKE", "LOITER", "RTL", "LAND")] == \
        [3, 17, 5, 6, 9]
    assert [mode_command("ardupilot", "rover", n)[1][1] for n in ("MANUAL", "HOLD", "GUIDED", "AUTO", "RTL")] == \
        [0, 4, 15, 10, 11]
    with pytest.raises(LinkError, match="rover has no mode 'LOITER'"):
        mode_command("ardupilot", "rover", "LOITER")


def test_vehicle_kind__from_heartbeat_type_else_profile():
    assert vehicle_kind(mavlink.MAV_TYPE_QUADROTOR) == "copter"
    assert vehicle_kind(mavlink.MAV_TYPE_GROUND_ROVER) == "rover"
    assert vehicle_kind(None, is_air=False) == "rover"
    with pytest.raises(LinkError):
        vehicle_kind(None)


def test_resume_seq__the_speed_item_before_the_first_route_waypoint_is_not_skipped():
    assert resume_seq(COPTER, 3) == 2
    assert resume_seq(ROVER, 2) == 1
    assert resume_seq(COPTER, 4) == 4  # a NAV item before: nothing to run first
    assert resume_seq(ROVER, 1) == 1  # never back to home
    assert takeoff_seq(COPTER) == 1 and takeoff_seq(ROVER) is None


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class ScriptedVehicle:
    """A link whose vehicle answers commands like ArduPilot: arming refused ``refuse_arm`` times."""

    def __init__(self, mav_type: int, *, refuse_arm: int = 0, stays_armed: bool = True) -> None:
        self.clock = _Clock()
        self.target_system, self.target_component = 1, 1
        self.telemetry = Telemetry(system_id=1, component_id=1)
        self.mav_type = mav_type
        self.refuse_arm = refuse_arm
        self.stays_armed = stays_armed
        self.sent: list[tuple] = []
        self.inbox: list = []
        self.custom_mode, self.armed = 0, False
        self._beat()
        self.recv(0.0)  # the vehicle's first heartbeat is known before any command
        self.inbox.append(self._msg(mavlink.MAVLink_global_position_int_message(0, 501200000, 85200000, 127000, 0,
                                                                                0, 0, 0, 0)))
        self.inbox.append(self._msg(mavlink.MAVLink_home_position_message(501200000, 85200000, 127000, 0, 0, 0,
                                                                          [1, 0, 0, 0], 0, 0, 0)))

    def _msg(self, m):
        m.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
        return m

    def _beat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        self.inbox.append(self._msg(mavlink.MAVLink_heartbeat_message(self.mav_type, 3, base, self.custom_mode, 4, 3)))

    def send(self, m) -> None:
        cmd, p = m.command, (m.param1, m.param2)
        self.sent.append((cmd, p))
        result = 0
        if cmd == MAV_CMD_COMPONENT_ARM_DISARM:
            if self.refuse_arm > 0:
                self.refuse_arm -= 1
                result = 4
                self.inbox.append(self._msg(mavlink.MAVLink_statustext_message(3, b"PreArm: Need Position Estimate")))
            else:
                self.armed = True
        elif cmd == MAV_CMD_DO_SET_MODE:
            self.custom_mode = int(p[1])
        elif cmd == MAV_CMD_MISSION_START:
            if self.stays_armed:  # the mission runs: the current item moves on
                self.inbox.append(self._msg(mavlink.MAVLink_mission_current_message(3)))
            else:
                self.armed = False
        self.inbox.append(self._msg(mavlink.MAVLink_command_ack_message(cmd, result)))
        self._beat()

    def recv(self, timeout_s: float):
        if self.inbox:
            m = self.inbox.pop(0)
            self.telemetry.update(self.clock.t, m)
            return m
        self.clock.t += timeout_s
        self._beat()  # the vehicle's periodic heartbeat
        return None


class _Client:
    def __init__(self, link) -> None:
        self.link, self.current = link, []

    def set_current(self, seq: int) -> None:
        self.current.append(seq)
        self.link.sent.append(("set_current", seq))


def test_start_mission__arducopter_guided_arm_takeoff_current_auto_mission_start():
    link = ScriptedVehicle(mavlink.MAV_TYPE_QUADROTOR, refuse_arm=2)
    vc = VehicleControl(link)
    vc.start_mission(_Client(link), COPTER, timings=StartTimings(arm_timeout_s=30, arm_retry_s=1))
    steps = [s[0] if s[0] != MAV_CMD_DO_SET_MODE else ("mode", s[1][1]) for s in link.sent]
    assert steps == [("mode", 4), 400, 400, 400, "set_current", ("mode", 3), 300]
    assert link.sent[4] == ("set_current", 1)
    assert "PreArm: Need Position Estimate" in vc.texts


def test_start_mission__rover_first_item_current_arm_auto():
    link = ScriptedVehicle(mavlink.MAV_TYPE_GROUND_ROVER)
    vc = VehicleControl(link)
    vc.start_mission(_Client(link), ROVER, first_seq=1)
    steps = [s[0] if s[0] != MAV_CMD_DO_SET_MODE else ("mode", s[1][1]) for s in link.sent]
    assert steps == ["set_current", 400, ("mode", 10), 300] and link.sent[0] == ("set_current", 1)


def test_start_mission__arming_refused_until_the_timeout_says_why():
    link = ScriptedVehicle(mavlink.MAV_TYPE_QUADROTOR, refuse_arm=100)
    with pytest.raises(LinkError, match=r"arming refused \d+ times over 5 s .*FAILED.*Need Position Estimate"):
        VehicleControl(link).start_mission(_Client(link), COPTER,
                                           timings=StartTimings(arm_timeout_s=5, arm_retry_s=1))


def test_start_mission__a_copter_that_disarms_after_the_start_is_a_failure():
    link = ScriptedVehicle(mavlink.MAV_TYPE_QUADROTOR, stays_armed=False)
    with pytest.raises(LinkError, match="the mission did not start: disarmed"):
        VehicleControl(link).start_mission(_Client(link), COPTER)


def test_start_mission__a_mission_that_never_moves_on_is_a_failure():
    link = ScriptedVehicle(mavlink.MAV_TYPE_GROUND_ROVER)
    link.send = _no_progress(link.send, link)
    with pytest.raises(LinkError, match="did not start within 2 s: still at item"):
        VehicleControl(link).start_mission(_Client(link), ROVER, timings=StartTimings(confirm_s=2))


def _no_progress(send, link):
    def wrapped(m):
        send(m)
        link.inbox = [x for x in link.inbox if x.get_type() != "MISSION_CURRENT"]
    return wrapped


def test_start_mission__copter_without_takeoff_item_refused_before_sending_anything():
    link = ScriptedVehicle(mavlink.MAV_TYPE_QUADROTOR)
    with pytest.raises(LinkError, match="Missing Takeoff Cmd"):
        VehicleControl(link).start_mission(_Client(link), ROVER)
    assert link.sent == []


class _LossyVehicle(ScriptedVehicle):
    """Loses the first ``lose`` COMMAND_LONG frames (no answer), answers the rest."""

    def __init__(self, mav_type: int, *, lose: int) -> None:
        super().__init__(mav_type)
        self.lose = lose
        self.confirmations: list[int] = []

    def send(self, m) -> None:
        self.confirmations.append(int(m.confirmation))
        if self.lose > 0:
            self.lose -= 1
            return
        super().send(m)


def test_set_mode__a_lost_command_is_sent_again_with_confirmation_incremented():
    link = _LossyVehicle(mavlink.MAV_TYPE_QUADROTOR, lose=2)
    VehicleControl(link).set_mode("BRAKE")
    assert link.confirmations == [0, 1, 2]
    assert link.custom_mode == 17
    assert 1.9 <= link.clock.t <= 2.6  # resent every second, answered at the third send


def test_command__not_resent_unless_asked_and_no_ack_names_the_sends():
    link = _LossyVehicle(mavlink.MAV_TYPE_QUADROTOR, lose=10)
    with pytest.raises(LinkError, match=r"no COMMAND_ACK for command 300 within 3 s$"):
        VehicleControl(link).command(MAV_CMD_MISSION_START, timeout_s=3.0)  # twice would restart the mission
    assert link.confirmations == [0]
    link = _LossyVehicle(mavlink.MAV_TYPE_QUADROTOR, lose=10)
    with pytest.raises(LinkError, match=r"within 3 s \(3 sends\)"):
        VehicleControl(link).set_mode("LOITER", timeout_s=3.0)
    assert link.confirmations == [0, 1, 2]
