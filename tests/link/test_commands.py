"""``gdgaco-mav upload`` / ``download`` end to end against a loopback UDP mission server."""

from __future__ import annotations

from gdgaco_mav.cli import main
from gdgaco_mav.link.verify import readback_differences
from gdgaco_mav.mission.files import read_mission, write_mission
from gdgaco_mav.mission.mission import Mission
from tests.link._peers import HOME, ArduPilotLikeServer, SocketServer, waypoints


def mission(n: int = 8) -> Mission:
    return Mission(items=tuple(waypoints(n)), autopilot="ardupilot", vehicle_type=2,
                   home_lat_deg=HOME.lat_deg, home_lon_deg=HOME.lon_deg, home_alt_amsl_m=584.0)


def test_upload_then_download__round_trip_through_files(tmp_path, capsys):
    src = write_mission(tmp_path / "m.waypoints", mission())
    out = tmp_path / "back.plan"
    with SocketServer() as srv:
        url = f"udpout:127.0.0.1:{srv.port}"
        assert main(["upload", "--connect", url, str(src), "--verify", "--timeout", "5"]) == 0
        assert "uploaded 8 items to system 1 and verified" in capsys.readouterr().out
        assert main(["download", "--connect", url, "--out", str(out), "--timeout", "5"]) == 0
    assert "downloaded 8 items" in capsys.readouterr().out
    back = read_mission(out)
    assert back.autopilot == "ardupilot"
    assert (back.home_lat_deg, back.home_lon_deg) == (HOME.lat_deg, HOME.lon_deg)
    assert readback_differences(list(read_mission(src).items), list(back.items)) == []


def test_upload__refused_mission_exits_4_naming_the_result(tmp_path, capsys):
    src = write_mission(tmp_path / "m.plan", mission())
    with SocketServer(ArduPilotLikeServer(nack_seq=3)) as srv:
        code = main(["upload", "--connect", f"udpout:127.0.0.1:{srv.port}", str(src), "--timeout", "5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 4
    assert err[-1].startswith("gdgaco-mav upload: error: ") and "MAV_MISSION_INVALID_PARAM5_X" in err[-1]


def test_upload__bad_file_exits_2_before_connecting(tmp_path, capsys):
    bad = tmp_path / "bad.waypoints"
    bad.write_text("not a mission\n")
    code = main(["upload", "--connect", "udpout:127.0.0.1:9", str(bad)])
    assert code == 2 and "bad.waypoints" in capsys.readouterr().err


def test_upload__no_vehicle_exits_4(tmp_path, capsys):
    src = write_mission(tmp_path / "m.plan", mission())
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    code = main(["upload", "--connect", f"udpout:127.0.0.1:{s.getsockname()[1]}", str(src), "--timeout", "0.3"])
    s.close()
    assert code == 4 and "no heartbeat" in capsys.readouterr().err


def test_download__bad_out_extension_exits_2(tmp_path, capsys):
    code = main(["download", "--connect", "udpout:127.0.0.1:9", "--out", str(tmp_path / "x.json")])
    assert code == 2 and "--out" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def px4_server() -> SocketServer:
    from gdgaco_mav.link.mavlink import mavlink

    return SocketServer(ArduPilotLikeServer(px4=True), autopilot=mavlink.MAV_AUTOPILOT_PX4)


def test_download__px4_takes_home_from_home_position(tmp_path, capsys):
    from gdgaco_mav.link.mavlink import mavlink

    px4 = Mission(items=tuple(waypoints(4, ardupilot=False)), autopilot="px4", vehicle_type=2,
                  home_lat_deg=HOME.lat_deg, home_lon_deg=HOME.lon_deg, home_alt_amsl_m=584.0)
    src = write_mission(tmp_path / "px4.plan", px4)
    with px4_server() as srv:
        url = f"udpout:127.0.0.1:{srv.port}"
        assert main(["upload", "--connect", url, str(src), "--verify", "--timeout", "5"]) == 0
        srv.extra.append(mavlink.MAVLink_home_position_message(-353000000, 1491000000, 600000, 0, 0, 0,
                                                               [1, 0, 0, 0], 0, 0, 0))
        assert main(["download", "--connect", url, "--out", str(tmp_path / "back.plan"), "--timeout", "5"]) == 0
    back = read_mission(tmp_path / "back.plan")
    assert back.autopilot == "px4" and readback_differences(list(px4.items), list(back.items), autopilot="px4") == []
    assert (back.home_lat_deg, back.home_lon_deg, back.home_alt_amsl_m) == (-35.3, 149.1, 600.0)


def test_download__px4_without_home_position_fails_and_writes_nothing(tmp_path, capsys):
    with px4_server() as srv:
        code = main(["download", "--connect", f"udpout:127.0.0.1:{srv.port}", "--out",
                     str(tmp_path / "back.plan"), "--timeout", "1.5"])
    assert code == 4 and "HOME_POSITION" in capsys.readouterr().err
    assert not (tmp_path / "back.plan").exists()
