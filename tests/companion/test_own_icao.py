"""The autopilot's ADSB_ICAO_ID is asked for at connect and taken whenever its PARAM_VALUE comes:
the vehicle's own ADS-B reports never become a threat, and the start does not wait for the answer."""

from __future__ import annotations

import types

from gdgaco_mav.companion.supervisor import CompanionService
from gdgaco_mav.config import load_config
from gdgaco_mav.link.mavlink import mavlink


class Table:
    def __init__(self) -> None:
        self.own: list[int] = []

    def add_own_icao(self, icao: int) -> None:
        self.own.append(icao)


def _svc(table):
    return types.SimpleNamespace(_own_icao=None, runner=types.SimpleNamespace(table=table), cfg=load_config())


def test_param_value_of_adsb_icao_id_becomes_the_own_ship():
    svc = _svc(Table())
    msg = mavlink.MAVLink_param_value_message(b"ADSB_ICAO_ID", float(0xC0FFEE), 6, 900, 12)
    CompanionService._on_message(svc, msg)
    assert svc._own_icao == 0xC0FFEE and svc.runner.table.own == [0xC0FFEE]
    CompanionService._on_message(svc, msg)  # the same answer again: once
    assert svc.runner.table.own == [0xC0FFEE]


def test_other_params_and_unset_addresses_are_ignored():
    svc = _svc(Table())
    CompanionService._on_message(svc, mavlink.MAVLink_param_value_message(b"ADSB_ICAO_ID", 0.0, 6, 900, 12))
    CompanionService._on_message(svc, mavlink.MAVLink_param_value_message(b"WPNAV_SPEED", 500.0, 9, 900, 13))
    CompanionService._on_message(svc, mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3))
    assert svc._own_icao is None and svc.runner.table.own == []


def test_request_is_sent_at_connect():
    sent = []
    link = types.SimpleNamespace(target_system=1, target_component=1, send=sent.append)
    CompanionService._ask_own_icao(types.SimpleNamespace(cfg=load_config()), link)
    assert sent and sent[0].get_type() == "PARAM_REQUEST_READ"
    pid = sent[0].param_id
    assert (pid if isinstance(pid, str) else pid.decode()).rstrip("\x00") == "ADSB_ICAO_ID"
