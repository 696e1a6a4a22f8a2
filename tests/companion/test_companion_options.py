"""[companion] in the config file and the command line: options win, paths from the config's folder."""

from __future__ import annotations

import argparse

import pytest

from gdgaco_mav.cli import build_parser
from gdgaco_mav.commands.companion import options
from gdgaco_mav.config import load_config
from gdgaco_mav.errors import UsageError


def _args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["companion", *argv])


def test_config_file_alone_runs_the_service_with_paths_from_its_directory(tmp_path):
    cfg_path = tmp_path / "etc" / "companion.toml"
    cfg_path.parent.mkdir()
    cfg_path.write_text('[companion]\nconnect = "udpin:127.0.0.1:14551"\ndem = ["dem/N50E008.hgt"]\n'
                        'goal_from_mission = true\nvehicle = "copter"\ndry_run = true\nmax_time_s = 120.0\n')
    args = _args("--config", str(cfg_path))
    o = options(args, load_config(cfg_path))
    assert o.connect == "udpin:127.0.0.1:14551" and o.goal_from_mission and o.goal is None
    assert o.dem == (str(tmp_path / "etc" / "dem" / "N50E008.hgt"),)
    assert o.vehicle == "copter" and o.dry_run and o.max_time_s == 120.0


def test_command_line_options_override_the_config(tmp_path):
    cfg_path = tmp_path / "c.toml"
    cfg_path.write_text('[companion]\nconnect = "udpin:127.0.0.1:14551"\ndem = ["a.tif"]\ngoal = "50.1,8.5"\n'
                        'margin_m = 500.0\n')
    o = options(_args("--config", str(cfg_path), "--connect", "tcp:127.0.0.1:5760", "--goal", "50.2,8.6",
                      "--margin", "900", "--dem", "b.tif"), load_config(cfg_path))
    assert o.connect == "tcp:127.0.0.1:5760" and o.goal == (50.2, 8.6) and o.margin_m == 900.0 and o.dem == ("b.tif",)


@pytest.mark.parametrize("toml, argv, message", [
    ("", ["--dem", "a.tif", "--goal", "50,8"], "--connect URL is required"),
    ("", ["--connect", "tcp:x:1", "--goal", "50,8"], "--dem FILE... is required"),
    ("", ["--connect", "tcp:x:1", "--dem", "a.tif"], "--goal LAT,LON or --goal-from-mission is required"),
    ('[companion]\ngoal = "north"\n', ["--connect", "tcp:x:1", "--dem", "a.tif"], r"\[companion\] goal:"),
])
def test_what_is_missing_is_said_in_one_line(tmp_path, toml, argv, message):
    p = tmp_path / "c.toml"
    p.write_text(toml)
    with pytest.raises(UsageError, match=message):
        options(_args("--config", str(p), *argv), load_config(p))
