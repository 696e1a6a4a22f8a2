"""Real ArduCopter SITL with its ADS-B simulator: the traffic reaches the product's traffic table
at the right heights.

The simulator (ArduPilot ``libraries/SITL/SIM_ADSB.cpp``) spawns each aircraft at exactly
``SIM_ADSB_ALT`` above SITL's home (``position.z = -fabsf(adsb_altitude_m)``), gives it a constant
vertical rate drawn from N(3, 3) m/s up (``velocity_ef.z = rand_normal(-3, 3)``, NED; zero for a
point obstacle), re-spawns it when it leaves ``SIM_ADSB_RADIUS`` or reaches the ground, and reports
``altitude = -position.z`` (height above home) labelled ``ADSB_ALTITUDE_TYPE_PRESSURE_QNH`` with
``ver_velocity = -velocity_ef.z``. So every report's height h satisfies h = SIM_ADSB_ALT + w·τ
with w its reported vertical rate and τ ≥ 0 the time since the aircraft spawned (τ at most the
simulated time since boot), and h ≥ 0: that is the band the heights are checked against.

The product's own link (:class:`MavlinkLink` on SERIAL2, as the companion opens it) decodes the
ADSB_VEHICLE that ArduPilot forwards; two :class:`TrafficTable` built as the companion builds
them (``traffic_table``, with the config overridden by the traffic options) take the same reports:
one with ``--traffic-source 1=home`` (docs/companion.md), one with the defaults. The truth is
SITL's own HOME_POSITION (the SERIAL0 monitor) and the raw messages, not the product's decoding.
"""

from __future__ import annotations

import argparse
import math
import time

from gdgaco_mav.commands._trafficargs import add_traffic_arguments, with_traffic_args
from gdgaco_mav.config import load_config
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link.connection import MavlinkLink
from gdgaco_mav.link.traffic_decode import traffic_table
from gdgaco_mav.world.traffic import Outcome
from sitl_tests.real.conftest import COPTER_HOME, SPEEDUP, real_sitl_marks
from sitl_tests.real.sitl import RealSitl

pytestmark = real_sitl_marks()

INSTANCE = 3  # TCP 5790..5793; SERIAL1 (5792) is the ADS-B simulator's, the product takes SERIAL2
SIM_ADSB = {"SIM_ADSB_COUNT": 8, "SIM_ADSB_RADIUS": 1500, "SIM_ADSB_ALT": 520, "SIM_ADSB_TX": 1, "ADSB_TYPE": 1}
COLLECT_WALL_S = 12.0  # × 8 speed-up ≈ 96 s simulated: several spawns of each of the 8 aircraft
IMPLAUSIBLE = ("implausible_speed", "implausible_altitude")
TAKEN = (Outcome.NEW_TRACK, Outcome.ACCEPTED, Outcome.RESET)


def _table(cfg_args: list[str], frame: LocalFrame, home_alt_amsl_m: float):
    p = argparse.ArgumentParser()
    add_traffic_arguments(p)
    cfg = with_traffic_args(load_config(None), p.parse_args(cfg_args))
    return traffic_table(frame, cfg, home_alt_amsl_m=home_alt_amsl_m, link=None)


def test_adsb_sim__traffic_reaches_the_table_above_home_with_traffic_source_1_home(dem, tmp_path_factory):
    work = tmp_path_factory.mktemp(f"sitl-copter-adsb-{INSTANCE}")
    parm = work / "adsb.parm"
    parm.write_text("".join(f"{k} {v}\n" for k, v in SIM_ADSB.items()))
    lat, lon = COPTER_HOME
    sitl = RealSitl("copter", instance=INSTANCE, home=(lat, lon, round(dem.bilinear(lat, lon), 1), 0.0),
                    speedup=SPEEDUP, workdir=work, defaults=(parm,)).start()
    rows = []  # (raw ADSB_VEHICLE, outcome/track with 1=home, outcome/track default, simulated s since boot)
    try:
        link = MavlinkLink.open(f"tcp:127.0.0.1:{sitl.port(2)}", params=load_config(None).link)
        try:
            link.wait_heartbeat(timeout_s=30.0)
            link.request_streams()
            end = time.time() + 30.0
            while sitl.monitor.home is None or link.telemetry.state.home_alt_amsl_m is None:
                assert time.time() < end, "no HOME_POSITION from SITL within 30 s"
                link.recv(0.1)
            home = sitl.monitor.home  # SITL's own HOME_POSITION, from the SERIAL0 monitor
            frame = LocalFrame(origin_lat_deg=home[0], origin_lon_deg=home[1])
            state_home = link.telemetry.state.home_alt_amsl_m
            with_setting = _table(["--traffic-source", "1=home"], frame, state_home)
            default = _table([], frame, state_home)
            link.telemetry.drain_traffic()
            t0 = link.clock()
            end = time.time() + COLLECT_WALL_S
            while time.time() < end:
                msg = link.recv(0.1)
                reports = link.telemetry.drain_traffic()
                if msg is None or msg.get_type() != "ADSB_VEHICLE":
                    continue
                assert len(reports) == 1, reports
                now = (link.clock() - t0) * SPEEDUP  # the companion's clock with --time-scale 8
                got = []
                for table in (with_setting, default):
                    table.set_home_altitude(link.telemetry.state.home_alt_amsl_m)  # as Runner._ingest does
                    outcome = table.ingest(reports[0], now)
                    got.append((outcome, {t.key: t for t in table.tracks(now)}.get(reports[0].key)))
                boot_s = sitl.monitor.samples[-1].t_boot_s if sitl.monitor.samples else math.inf
                rows.append((msg, got[0], got[1], boot_s, now))
        finally:
            link.close()
    finally:
        sitl.stop()

    alt_m = SIM_ADSB["SIM_ADSB_ALT"]
    assert rows, "no ADSB_VEHICLE reached the product's link"
    icaos = {m.ICAO_address for m, *_ in rows}
    assert len(icaos) >= SIM_ADSB["SIM_ADSB_COUNT"], f"only {len(icaos)} simulated aircraft seen"
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m, *_ in rows} == {(1, 1)}
    heights, taus, diffs = [], [], []
    for m, (o_set, tr_set), (o_def, tr_def), boot_s, _ in rows:
        h = m.altitude / 1000.0  # the simulator's height above home, as sent
        w = m.ver_velocity / 100.0
        heights.append(h)
        # the band SIM_ADSB_ALT implies: spawned at alt_m, constant rate since, never below home
        assert h >= 0.0, (m.ICAO_address, h)
        if abs(w) < 0.05:
            assert abs(h - alt_m) <= 0.05 * boot_s + 0.5, (m.ICAO_address, h, w)
        else:
            tau = (h - alt_m) / w
            taus.append(tau)
            assert -1.0 <= tau <= boot_s * (1 + 0.01 / abs(w)) + 1.0, (m.ICAO_address, h, w, tau, boot_s)
        assert o_set.value not in IMPLAUSIBLE and o_def.value not in IMPLAUSIBLE, (m.ICAO_address, o_set, o_def)
        assert (o_set.rejected, o_set.value) == (o_def.rejected, o_def.value)  # the datum changes only z
        if o_set not in TAKEN:
            continue  # a duplicate, or rejected (the track keeps its last position)
        # with 1=home: AMSL = SITL's home AMSL + the reported height
        assert tr_set.altitude_datum == "home"
        assert abs(tr_set.z_m - (home[2] + h)) < 1e-3, (tr_set.z_m, home[2], h)
        # default: the QNH label believed, the height above home taken as AMSL
        assert tr_def.altitude_datum == "qnh"
        assert abs(tr_def.z_m - h) < 1e-3, (tr_def.z_m, h)
        diffs.append(tr_set.z_m - tr_def.z_m)
    for table in (with_setting, default):
        assert not any(table.rejected[k] for k in IMPLAUSIBLE), dict(table.rejected)
        assert not table.altitude_refused, dict(table.altitude_refused)
    assert diffs and all(abs(d - home[2]) < 1e-3 for d in diffs)
    assert len(with_setting.tracks(now)) > 0
    print(f"\nadsb sim: {len(rows)} ADSB_VEHICLE in {COLLECT_WALL_S:g} s wall ({len(icaos)} ICAO), "
          f"SITL home {home[2]:.2f} m AMSL (link's {state_home:.2f}); heights above home "
          f"{min(heights):.1f}..{max(heights):.1f} m (SIM_ADSB_ALT {alt_m}), spawn age "
          f"{min(taus, default=0):.1f}..{max(taus, default=0):.1f} s sim (boot {rows[-1][3]:.0f} s); "
          f"1=home AMSL {home[2] + min(heights):.1f}..{home[2] + max(heights):.1f} m, default "
          f"{min(heights):.1f}..{max(heights):.1f} m (difference {min(diffs):.2f}..{max(diffs):.2f} m); "
          f"accepted {with_setting.accepted}/{default.accepted}, rejected {dict(with_setting.rejected)}/"
          f"{dict(default.rejected)}, live tracks {len(with_setting.tracks(now))}")
