"""Specs of the mission files: .plan (QGroundControl JSON) and QGC WPL 110, checked by
independent readers (MAVSDK's importers and pymavlink's MAVWPLoader)."""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.errors import MissionFileError
from gdgaco_mav.mission import MissionItem, build_mission, read_mission, write_mission
from gdgaco_mav.mission.items import deg_to_e7

COPTER = load_vehicle("copter")
UGV = load_vehicle("ugv")
ROUTE = [(-33.95, 18.88, 40.0), (-33.9512345, 18.8823456, 45.5), (-33.953, 18.884, 41.25)]


def _mission(autopilot="ardupilot", profile=COPTER, route=ROUTE, alt_frame="relative"):
    return build_mission(route, profile=profile, autopilot=autopilot, alt_frame=alt_frame, home_alt_amsl_m=123.456)


# --- round trips ---------------------------------------------------------------------------
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
@pytest.mark.parametrize("profile", [COPTER, UGV], ids=["copter", "ugv"])
@pytest.mark.parametrize("ext", [".plan", ".waypoints", ".txt"])
def test_round_trip_is_equal(tmp_path, autopilot, profile, ext):
    m = _mission(autopilot, profile)
    path = write_mission(tmp_path / f"m{ext}", m)
    back = read_mission(path, autopilot=autopilot, hover_speed_m_s=m.hover_speed_m_s)
    assert back == m


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lats=st.lists(st.floats(-89.9, 89.9), min_size=2, max_size=6),
       lon0=st.floats(-179.0, 179.0), alt=st.floats(-400.0, 9000.0), frame=st.sampled_from(["relative", "terrain", "amsl"]))
def test_round_trip_any_route(tmp_path, lats, lon0, alt, frame):
    route = [(lat, lon0 + 0.001 * i, alt + i) for i, lat in enumerate(lats)]
    m = _mission("ardupilot", COPTER, route, frame)
    for ext in (".plan", ".waypoints"):
        assert read_mission(write_mission(tmp_path / f"r{ext}", m), hover_speed_m_s=m.hover_speed_m_s) == m


# --- the .plan layout ---------------------------------------------------------------------
def test_plan_has_the_qgc_fields(tmp_path):
    m = _mission("ardupilot")
    doc = json.loads(write_mission(tmp_path / "m.plan", m).read_text())
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "gdgaco-mav")
    mis = doc["mission"]
    assert (mis["version"], mis["firmwareType"], mis["vehicleType"]) == (2, 3, 2)
    assert (mis["cruiseSpeed"], mis["hoverSpeed"]) == (8.0, 5.0)
    assert mis["plannedHomePosition"] == [-33.95, 18.88, 123.46]
    assert mis["globalPlanAltitudeMode"] == 1
    assert doc["geoFence"] == {"version": 2, "circles": [], "polygons": []}
    assert doc["rallyPoints"] == {"version": 2, "points": []}
    items = mis["items"]
    assert len(items) == len(m.route_items)  # home lives in plannedHomePosition
    takeoff = items[0]
    assert takeoff["type"] == "SimpleItem" and takeoff["command"] == 22 and takeoff["frame"] == 3
    assert takeoff["params"] == [0.0, 0.0, 0.0, None, -33.95, 18.88, 40.0]  # NaN yaw -> null
    assert takeoff["autoContinue"] is True
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    assert all({"Altitude", "AltitudeMode", "AMSLAltAboveTerrain"} <= it.keys() for it in items)
    assert items[2]["params"][4:6] == [-33.9512345, 18.8823456]  # 7 decimals kept


@pytest.mark.parametrize("frame,mode", [("relative", 1), ("amsl", 2), ("terrain", 4)])
def test_plan_altitude_mode_follows_frame(tmp_path, frame, mode):
    doc = json.loads(write_mission(tmp_path / "m.plan", _mission(alt_frame=frame)).read_text())
    assert doc["mission"]["globalPlanAltitudeMode"] == mode
    assert doc["mission"]["items"][0]["AltitudeMode"] == mode


def test_plan_px4_firmware_type(tmp_path):
    doc = json.loads(write_mission(tmp_path / "m.plan", _mission("px4")).read_text())
    assert doc["mission"]["firmwareType"] == 12


# --- the WPL layout -----------------------------------------------------------------------
def test_wpl_lines_are_tab_separated_with_home_at_index_0(tmp_path):
    m = _mission("ardupilot")
    lines = write_mission(tmp_path / "m.waypoints", m).read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [line.split("\t") for line in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert [int(r[0]) for r in rows] == list(range(len(m.items)))
    assert rows[0][8:11] == ["-33.9500000", "18.8800000", "123.46"]
    assert rows[3][8:10] == ["-33.9512345", "18.8823456"]
    assert rows[1][7] == "NaN"


def test_wpl_px4_gets_a_home_line_that_is_not_an_item(tmp_path):
    m = _mission("px4")
    lines = write_mission(tmp_path / "m.waypoints", m).read_text().splitlines()
    assert len(lines) == 1 + 1 + len(m.items)
    assert lines[1].split("\t")[8:11] == ["-33.9500000", "18.8800000", "123.46"]
    assert lines[2].split("\t")[3] == "22"


def test_wpl_reader_infers_vehicle_type_and_cruise_speed(tmp_path):
    read_ugv = read_mission(write_mission(tmp_path / "u.waypoints", _mission(profile=UGV)))
    read_cop = read_mission(write_mission(tmp_path / "c.waypoints", _mission(profile=COPTER)))
    assert (read_ugv.vehicle_type, read_cop.vehicle_type) == (10, 2)
    assert (read_ugv.cruise_speed_m_s, read_cop.cruise_speed_m_s) == (1.5, 8.0)


# --- independent readers ------------------------------------------------------------------
def _from_mavsdk(it) -> MissionItem:
    return MissionItem(seq=it.seq, frame=it.frame, command=it.command, current=it.current,
                       autocontinue=it.autocontinue, param1=it.param1, param2=it.param2, param3=it.param3,
                       param4=it.param4, x=it.x, y=it.y, z=it.z, mission_type=it.mission_type)


@pytest.fixture(scope="module")
def mavsdk_systems():
    """MAVSDK (native 4.x binding) needs a System for its importers: feed it one heartbeat per
    autopilot over a ``raw://`` connection (no sockets). Yields {MAV_AUTOPILOT: MissionRaw}."""
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw

    from gdgaco_mav.link.mavlink import mavlink

    class _Sink:
        def write(self, data):
            pass

    out, instances = {}, []
    for autopilot in (3, 12):
        sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
        sdk.add_any_connection("raw://")
        enc = mavlink.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
        sdk.pass_received_raw_bytes(enc.heartbeat_encode(2, autopilot, 0, 0, 0).pack(enc))
        deadline = time.monotonic() + 5.0
        while not sdk.system_count() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert sdk.system_count() == 1, "MAVSDK did not see the heartbeat"
        out[autopilot] = MissionRaw(sdk.get_systems()[0])
        instances.append(sdk)
    yield out
    for sdk in instances:
        sdk.destroy()


@pytest.mark.parametrize("autopilot,ap_id", [("ardupilot", 3), ("px4", 12)])
@pytest.mark.parametrize("profile", [COPTER, UGV], ids=["copter", "ugv"])
@pytest.mark.parametrize("alt_frame", ["relative", "terrain", "amsl"])
def test_mavsdk_reads_the_plan_items_we_built(tmp_path, mavsdk_systems, autopilot, ap_id, profile, alt_frame):
    m = _mission(autopilot, profile, alt_frame=alt_frame)
    path = write_mission(tmp_path / "m.plan", m)
    data = mavsdk_systems[ap_id].import_qgroundcontrol_mission(str(path))
    got = [_from_mavsdk(it) for it in data.mission_items]
    if m.has_home_item:
        # .plan keeps home only as plannedHomePosition; MAVSDK synthesises the ArduPilot home
        # item in MAV_FRAME_GLOBAL_INT (5), we in MAV_FRAME_GLOBAL (0) as ArduPilot reports it
        # on read-back. Both are AMSL and ArduPilot ignores item 0's frame: compare the rest.
        assert got[0].frame == 5 and m.items[0].frame == 0
        got[0] = MissionItem(**{**_fields(got[0]), "frame": 0})
    assert got == list(m.items)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_mavsdk_reads_the_waypoints_items_we_built(tmp_path, mavsdk_systems, autopilot):
    # MAVSDK's Mission Planner importer, on a PX4 system, returns every line as an item but
    # marks the first line current whatever the file says (and on an ArduPilot system it
    # prepends a second copy of home): apart from ``current`` the items are ours.
    m = _mission(autopilot)
    path = write_mission(tmp_path / "m.waypoints", m)
    got = [_from_mavsdk(it) for it in mavsdk_systems[12].import_mission_planner_mission(str(path)).mission_items]
    assert [it.current for it in got] == [1] + [0] * (len(got) - 1)
    if autopilot == "ardupilot":
        assert [_no_current(it) for it in got] == [_no_current(it) for it in m.items]
    else:  # line 0 is home only; the items follow, numbered from 1
        assert (got[0].x, got[0].y, got[0].z) == (deg_to_e7(m.home_lat_deg), deg_to_e7(m.home_lon_deg),
                                                  m.home_alt_amsl_m)
        assert [_no_current(it, seq_shift=-1) for it in got[1:]] == [_no_current(it) for it in m.items]


def _no_current(item: MissionItem, seq_shift: int = 0) -> MissionItem:
    return MissionItem(**{**_fields(item), "current": 0, "seq": item.seq + seq_shift})


def _fields(item: MissionItem) -> dict:
    return {name: getattr(item, name) for name in MissionItem.__dataclass_fields__}


@pytest.mark.parametrize("profile", [COPTER, UGV], ids=["copter", "ugv"])
def test_pymavlink_mavwp_reads_the_waypoints_items_we_built(tmp_path, profile):
    from gdgaco_mav.link.mavlink import mavutil  # noqa: F401  (MAVLink 2 before mavwp)
    from pymavlink import mavwp

    m = _mission("ardupilot", profile)
    path = write_mission(tmp_path / "m.waypoints", m)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(m.items)
    f32 = lambda v: float(np.float32(v))  # noqa: E731  MISSION_ITEM params are float32
    got = [MissionItem(seq=w.seq, frame=w.frame, command=w.command, current=w.current, autocontinue=w.autocontinue,
                       param1=f32(w.param1), param2=f32(w.param2), param3=f32(w.param3), param4=f32(w.param4),
                       x=deg_to_e7(w.x), y=deg_to_e7(w.y), z=f32(w.z)) for w in (loader.wp(i) for i in range(loader.count()))]
    assert got == list(m.items)


# --- bad input ----------------------------------------------------------------------------
def test_unknown_extension_is_refused(tmp_path):
    with pytest.raises(MissionFileError, match=r"unknown mission file extension '\.kml'"):
        write_mission(tmp_path / "m.kml", _mission())
    assert not (tmp_path / "m.kml").exists()
    with pytest.raises(MissionFileError, match="extension"):
        read_mission(tmp_path / "m")


def test_unwritable_path_is_a_mission_file_error(tmp_path):
    with pytest.raises(MissionFileError, match="does not exist"):
        write_mission(tmp_path / "nope" / "m.plan", _mission())
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(MissionFileError, match="cannot write"):
        write_mission(a_file / "m.plan", _mission())  # parent is not a directory (root can't either)
    (tmp_path / "d.plan").mkdir()
    with pytest.raises(MissionFileError, match="is a directory"):
        write_mission(tmp_path / "d.plan", _mission())


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_text("old\n")
    bad = _mission()
    item = bad.items[3]
    broken = MissionItem(**{**_fields(item), "param1": float("inf")})
    bad = type(bad)(**{**{n: getattr(bad, n) for n in bad.__dataclass_fields__},
                       "items": bad.items[:3] + (broken,) + bad.items[4:]})
    with pytest.raises(MissionFileError, match="infinite"):
        write_mission(path, bad)
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.waypoints"]


@pytest.mark.parametrize("text,match", [
    ("{", r"line 1: invalid JSON"),
    ('{"fileType": "Mission", "version": 1}', "fileType"),
    ('{"fileType": "Plan", "version": 1}', "missing field 'mission'"),
    ('{"fileType": "Plan", "version": 1, "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2,'
     ' "plannedHomePosition": [1, 2, 3], "items": [{"type": "SimpleItem", "command": 16, "frame": 6,'
     ' "params": [0, 0, 0, 0, 1, 2], "autoContinue": true}]}}', r"items\[0\]: field 'params': expected 7"),
    ('{"fileType": "Plan", "version": 1, "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2,'
     ' "plannedHomePosition": [1, 2, 3], "items": [{"type": "SimpleItem", "command": "x", "frame": 6,'
     ' "params": [0, 0, 0, 0, 1, 2, 3], "autoContinue": true}]}}', r"items\[0\]: field 'command'"),
    ('{"fileType": "Plan", "version": 1, "mission": {"version": 2, "firmwareType": 8, "vehicleType": 2,'
     ' "plannedHomePosition": [1, 2, 3], "items": []}}', "firmwareType 8"),
])
def test_malformed_plan_names_file_and_field(tmp_path, text, match):
    path = tmp_path / "bad.plan"
    path.write_text(text)
    with pytest.raises(MissionFileError, match=match) as err:
        read_mission(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("text,match", [
    ("QGC WPL 100\n", r"line 1: expected 'QGC WPL 110'"),
    ("QGC WPL 110\n", "no home line"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1.0\t2.0\t3.0\n", r"line 2: expected 12 tab-separated fields"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1.0\t2.0\t3.0\t1\n1\t0\t3\t16\t0\t0\t0\t0\tabc\t2.0\t3.0\t1\n",
     r"line 3: LAT: expected a number, got 'abc'"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1.0\t2.0\t3.0\t1\n5\t0\t3\t16\t0\t0\t0\t0\t1\t2.0\t3.0\t1\n",
     r"line 3: INDEX: expected 1, got 5"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1.0\t200.0\t3.0\t1\n", r"line 2: latitude/longitude out of range"),
])
def test_malformed_wpl_names_file_and_line(tmp_path, text, match):
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(MissionFileError, match=match) as err:
        read_mission(path)
    assert str(path) in str(err.value)


def test_missing_file_is_a_mission_file_error(tmp_path):
    with pytest.raises(MissionFileError, match="no such file"):
        read_mission(tmp_path / "absent.plan")


def test_mission_planner_written_file_is_read(tmp_path):
    # as Mission Planner writes it: home frame 0, current 1, 8 decimals, relative frame 3
    path = tmp_path / "mp.waypoints"
    path.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.36326220\t149.16523780\t584.090000\t1\n"
                    "1\t0\t3\t22\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t-35.36326220\t149.16523780\t20.000000\t1\n"
                    "2\t0\t3\t16\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t-35.36132560\t149.16338970\t50.000000\t1\n")
    m = read_mission(path)
    assert m.autopilot == "ardupilot" and m.vehicle_type == 2
    assert (m.home_lat_deg, m.home_lon_deg) == (-35.3632622, 149.1652378)
    assert math.isclose(m.home_alt_amsl_m, 584.09, rel_tol=1e-6)
    assert [it.command for it in m.items] == [16, 22, 16]
    assert m.items[2].x == -353613256 and m.items[2].z == 50.0


_F32 = st.floats(width=32, allow_nan=True, allow_infinity=False)
_FRAMES = st.sampled_from([0, 2, 3, 5, 6, 10, 11])


@st.composite
def _raw_missions(draw):
    """Arbitrary missions as an autopilot might return them (any frames, NaN params), with the
    first route item current (the one thing a .plan file does not store)."""
    autopilot = draw(st.sampled_from(["ardupilot", "px4"]))
    n = draw(st.integers(1, 8))
    items = []
    for seq in range(n):
        frame = draw(_FRAMES)
        glob = frame in (0, 3, 5, 6, 10, 11)
        x = draw(st.integers(-900_000_000, 900_000_000)) if glob else draw(st.integers(-1000, 1000))
        y = draw(st.integers(-1_800_000_000, 1_800_000_000)) if glob else draw(st.integers(-1000, 1000))
        items.append(MissionItem(seq=seq, frame=frame, command=draw(st.integers(16, 220)), current=0,
                                 autocontinue=draw(st.integers(0, 1)), param1=draw(_F32), param2=draw(_F32),
                                 param3=draw(_F32), param4=draw(_F32), x=x, y=y,
                                 z=draw(st.floats(-500, 10_000, width=32))))
    home_lat = draw(st.integers(-900_000_000, 900_000_000)) / 1e7
    home_lon = draw(st.integers(-1_800_000_000, 1_800_000_000)) / 1e7
    home_alt = draw(st.floats(-400, 9000, width=32))
    if autopilot == "ardupilot":  # item 0 is home, as the files carry it
        items[0] = MissionItem(seq=0, frame=0, command=16, x=deg_to_e7(home_lat), y=deg_to_e7(home_lon), z=home_alt)
    first = 1 if autopilot == "ardupilot" else 0
    if len(items) > first:
        items[first] = MissionItem(**{**_fields(items[first]), "current": 1})
    from gdgaco_mav.mission import Mission

    return Mission(items=tuple(items), autopilot=autopilot, vehicle_type=draw(st.sampled_from([2, 10])),
                   home_lat_deg=home_lat, home_lon_deg=home_lon, home_alt_amsl_m=home_alt,
                   cruise_speed_m_s=draw(st.floats(0, 30, width=32)), hover_speed_m_s=draw(st.floats(0, 20, width=32)))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mission=_raw_missions())
def test_plan_round_trip_of_arbitrary_items(tmp_path, mission):
    assert read_mission(write_mission(tmp_path / "a.plan", mission)) == mission


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mission=_raw_missions())
def test_wpl_round_trip_of_arbitrary_items(tmp_path, mission):
    back = read_mission(write_mission(tmp_path / "a.waypoints", mission), autopilot=mission.autopilot,
                        vehicle_type=mission.vehicle_type, cruise_speed_m_s=mission.cruise_speed_m_s,
                        hover_speed_m_s=mission.hover_speed_m_s)
    assert back == mission
