"""Records tests/data/ardupilot-copter-gcs-view*.tlog: what a second ground station hears while the
product changes the mission in flight, on real ArduCopter SITL (instance 2).

    .venv/bin/python -m sitl_tests.real.record_gcs_view OUT_DIR

The product's link (SERIAL1) goes through ``proxy.RecordingProxy`` (``OUT_DIR/product.tlog``); a
pymavlink "GCS" on SERIAL2 (system 255) asks for MISSION_CURRENT as Mission Planner does and records
every frame it receives (``OUT_DIR/gcs.tlog``; the copy in tests/data keeps the mission, parameter,
text and command messages only). In AUTO the product changes: item 7 (4 ahead, same count), item 2
(behind), appends item 8, uploads all 9 again with item 6 moved, then the first 7 only; and sends
one ``CC: Mission replaced`` STATUSTEXT. ``OUT_DIR/marks.json``: the wall time of each step. The
GCS also asks REQUEST_MESSAGE / PARAM_REQUEST_READ questions first (printed). A measurement
script, not a test: it takes ~60 s and a scratch SITL directory under /tmp/gcs."""
import os, sys, struct, threading, time, json
os.environ.setdefault("MAVLINK20", "1")
from dataclasses import replace
from pathlib import Path
from pymavlink import mavutil
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from gdgaco_mav.link.vehicle import VehicleControl
from gdgaco_mav.link.telemetry import statustext_message
from gdgaco_mav.mission.items import MissionItem, deg_to_e7
from sitl_tests.real.sitl import RealSitl
from sitl_tests.real.proxy import RecordingProxy
from sitl_tests.real.conftest import DEM_PATH, COPTER_HOME
from sitl_tests.real.track import Dem



def main() -> None:
    OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "/tmp/gcs/out2"); OUT.mkdir(exist_ok=True, parents=True)
    dem = Dem(DEM_PATH)
    lat, lon = COPTER_HOME
    sitl = RealSitl("copter", instance=2, home=(lat, lon, round(dem.bilinear(lat, lon), 1), 0.0), speedup=8.0,
                    workdir=Path("/tmp/gcs/sitl2")).start()
    def ev(*a): print(f"{time.time():.2f}", *a, flush=True)
    tlog = open(OUT / "gcs.tlog", "wb")
    gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{sitl.port(2)}", source_system=255, source_component=190)
    lock = threading.Lock()
    def gsend(fn):
        with lock:
            fn()
    last_hb = [0.0]
    def rec(m):
        tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(m.get_msgbuf())); tlog.flush()
    def pump(duration, want=None):
        end = time.time() + duration
        while time.time() < end:
            if time.time() - last_hb[0] > 1:
                gsend(lambda: gcs.mav.heartbeat_send(6, 8, 0, 0, 0)); last_hb[0] = time.time()
            m = gcs.recv_match(blocking=True, timeout=0.1)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            rec(m)
            if want and m.get_type() in want and want[m.get_type()](m):
                return m
        return None
    gcs.wait_heartbeat(timeout=30)
    gsend(lambda: gcs.mav.request_data_stream_send(1, 1, 2, 2, 1))  # EXTENDED_STATUS (MISSION_CURRENT) 2 Hz, as MP does
    pump(12)  # home set
    # job 2: REQUEST_MESSAGE HOME_POSITION after home; PARAM_REQUEST_READ
    for mid in (242, 0, 148):
        t0 = time.time(); gsend(lambda: gcs.mav.command_long_send(1, 1, 512, 0, mid, 0, 0, 0, 0, 0, 0))
        seq = []
        end = time.time() + 1.5
        while time.time() < end:
            m = gcs.recv_match(blocking=True, timeout=0.1)
            if m is None: continue
            rec(m)
            if m.get_type() == "COMMAND_ACK" and m.command == 512: seq.append(("ACK", m.result, round(time.time()-t0, 3)))
            elif m.get_msgId() == mid: seq.append((m.get_type(), round(time.time()-t0, 3)))
        ev("REQUEST_MESSAGE", mid, seq)
    for name in (b"MIS_TOTAL", b"NO_SUCH_PARAM"):
        t0 = time.time(); gsend(lambda: gcs.mav.param_request_read_send(1, 1, name, -1))
        m = pump(2.5, {"PARAM_VALUE": lambda m: True}); ev("PARAM_REQUEST_READ", name, m, round(time.time()-t0, 3))

    h_lat, h_lon = COPTER_HOME
    def wp(seq, north_m, alt=80.0):
        return MissionItem(seq=seq, frame=3, command=16, x=deg_to_e7(h_lat + north_m / 111320.0), y=deg_to_e7(h_lon), z=alt)
    items = [MissionItem(seq=0, frame=0, command=16, x=deg_to_e7(h_lat), y=deg_to_e7(h_lon), z=0.0),
             MissionItem(seq=1, frame=3, command=22, x=0, y=0, z=80.0)] + [wp(i, 150.0 * (i - 1)) for i in range(2, 8)]
    proxy = RecordingProxy(upstream=("127.0.0.1", sitl.port(1)), tlog=OUT / "product.tlog").start()
    marks = {}
    state = {}
    def product():
        try:
            with MavlinkLink.open(proxy.url) as link:
                link.wait_heartbeat(30); link.request_streams()
                client, vc = MissionClient(link), VehicleControl(link)
                client.upload(items, verify=True); ev("product: uploaded")
                vc.start_mission(client, items, is_air=True); ev("product: started")
                end = time.time() + 90
                while time.time() < end and link.telemetry.state.mission_seq != 2:
                    vc.wait(0.2)
                vc.wait(1.0)
                cur = lambda: link.telemetry.state.mission_seq
                marks["text"] = time.time(); link.send(statustext_message("CC: Mission replaced (8 it): reload", 5)); ev("product: statustext")
                vc.wait(3.0)
                m1 = [replace(it, y=it.y + deg_to_e7(0.001)) if it.seq == 7 else it for it in items]
                marks["far"] = time.time(); client.replace(m1, current_seq=cur()); ev("product: far item", client.last_replace, cur())
                vc.wait(3.0)
                m2 = [replace(it, y=it.y + deg_to_e7(0.0005)) if it.seq == 2 else it for it in m1]
                marks["flown"] = time.time(); client.replace(m2, current_seq=cur()); ev("product: flown item", client.last_replace, cur())
                vc.wait(3.0)
                m3 = m2 + [wp(8, 150.0 * 7)]
                marks["grow"] = time.time(); client.replace(m3, current_seq=cur()); ev("product: grow", client.last_replace, cur())
                vc.wait(3.0)
                m4 = [replace(it, y=it.y - deg_to_e7(0.001)) if it.seq == 6 else it for it in m3]
                marks["whole_same"] = time.time(); client.upload(m4, verify=True); ev("product: whole same count", cur())
                vc.wait(3.0)
                m5 = m4[:-2]
                marks["shrink"] = time.time(); client.replace(m5, current_seq=cur()); ev("product: shrink", client.last_replace, cur())
                state["final"] = m5
                vc.wait(3.0)
                vc.set_mode("RTL", is_air=True)
        except Exception as e:
            ev("product error", repr(e))
        state["done"] = True
    th = threading.Thread(target=product, daemon=True); th.start()
    while not state.get("done"):
        pump(0.5)
    pump(1.5)
    gsend(lambda: gcs.mav.mission_request_list_send(1, 1, 0))
    cnt = pump(3, {"MISSION_COUNT": lambda m: True})
    got = []
    for s in range(cnt.count if cnt else 0):
        gsend(lambda: gcs.mav.mission_request_int_send(1, 1, s, 0))
        got.append(pump(2, {"MISSION_ITEM_INT": lambda m, s=s: m.seq == s}))
    gsend(lambda: gcs.mav.mission_ack_send(1, 1, 0, 0))
    fin = state.get("final", [])
    ev("GCS download", len(got), "final", len(fin), "equal xy", [ (g.x, g.y) == (f.x, f.y) for g, f in zip(got[1:], fin[1:]) if g])
    json.dump(marks, open(OUT / "marks.json", "w"))
    tlog.close(); proxy.stop(); sitl.stop()
    # the copy kept in tests/data: the messages a mission view depends on
    KEEP = {"MISSION_CURRENT", "PARAM_VALUE", "STATUSTEXT", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK",
            "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_REQUEST_LIST", "COMMAND_ACK", "COMMAND_LONG",
            "HOME_POSITION", "AUTOPILOT_VERSION", "MISSION_ITEM_REACHED"}
    src_log = mavutil.mavlink_connection(str(OUT / "gcs.tlog"))
    with open(OUT / "ardupilot-copter-gcs-view.tlog", "wb") as f:
        while (x := src_log.recv_match()) is not None:
            if x.get_type() in KEEP:
                f.write(struct.pack(">Q", int(x._timestamp * 1e6)) + bytes(x.get_msgbuf()))


if __name__ == "__main__":
    main()
