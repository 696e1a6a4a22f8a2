"""Real ArduCopter SITL: a second ground station (SERIAL2) while the product (SERIAL1) replaces
the mission in flight. What ArduPilot gives that station — and nothing else does — is checked,
and the station's download after the change is the product's new mission."""

from __future__ import annotations

from sitl_tests.real.conftest import real_sitl_marks
from sitl_tests.real.gcs_flow import gcs_sees_replacement, request_answers

pytestmark = real_sitl_marks()


def test_copter__a_second_station_sees_the_in_flight_replacement_and_downloads_the_new_mission(fresh_sitl):
    sitl = fresh_sitl("copter", 2)
    view = gcs_sees_replacement(sitl.product_url, f"tcp:127.0.0.1:{sitl.port(2)}")
    print(f"\nGCS view: same count {sorted(view.kinds_after_same_count)}, grown {sorted(view.kinds_after_grow)}, "
          f"downloaded {view.downloaded} of {view.final}")
    assert view.error is None
    # same item count: ArduPilot's only notice is its "Auto mission changed" text (AUTO), and the
    # daemon's own text arrives because ArduPilot forwards it from the companion's port
    assert view.kinds_after_same_count == {"autopilot_text", "companion_text"}
    # a grown mission: PARAM_VALUE MIS_TOTAL and MISSION_CURRENT.total change too (no mission_id)
    assert view.kinds_after_grow == {"autopilot_text", "mis_total", "total"}
    assert view.download_differences == [] and view.downloaded == view.final == 9
    assert view.foreign_answers == 0  # the product's transfers were answered on its own link only

    # MAV_CMD_REQUEST_MESSAGE and PARAM_REQUEST_READ as a station (the fake's answers are held to these
    # in sitl_tests/test_gcs_view.py): HEARTBEAT, AUTOPILOT_VERSION and (home set) HOME_POSITION are
    # ACCEPTED and sent; an id ArduPilot cannot send is FAILED; MIS_TOTAL is an INT16 read by name
    # (index 65535), now 9 (home included); an unknown name gets no answer
    answers = request_answers(f"tcp:127.0.0.1:{sitl.port(2)}")
    print(f"requests: {answers}")
    assert answers[0] == (0, True) and answers[148] == (0, True) and answers[242] == (0, True)
    assert answers[9999] == (4, False)
    assert answers["MIS_TOTAL"] == (9.0, 4, 65535) and answers["NO_SUCH_PARAM"] is None
