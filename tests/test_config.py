"""Configuration loading: shipped files are valid; bad files fail naming file, key and type."""

from __future__ import annotations

import pytest

from gdgaco_mav.config import load_config, load_vehicle, vehicle_names
from gdgaco_mav.errors import ConfigError


def test_shipped_config_and_vehicles_load():
    cfg = load_config()
    assert cfg.planner.rho == 0.5
    assert set(vehicle_names()) >= {"ugv", "copter"}
    ugv = load_vehicle("ugv")
    assert ugv.vehicle.kind == "ground" and ugv.ground_energy is not None and not ugv.is_air
    copter = load_vehicle("copter")
    assert copter.is_air and copter.air.min_agl_m == 20.0


def test_user_config_overrides_key_by_key(tmp_path):
    f = tmp_path / "user.toml"
    f.write_text("[planner]\nants = 7\n")
    cfg = load_config(f)
    assert cfg.planner.ants == 7
    assert cfg.planner.rho == 0.5  # untouched default survives the merge


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("[planner]\nants = 'many'\n", "[planner] ants: expected int, got str"),
        ("[planner]\nrho = true\n", "[planner] rho: expected float, got bool"),
        ("[planner]\nbogus = 1\n", "[planner] bogus: unknown key"),
        ("[nosuch]\nx = 1\n", "nosuch: unknown key"),
        ("[planner]\nrho = 1.5\n", "rho: must be in (0, 1)"),
        ("[planner\n", "invalid TOML"),
    ],
)
def test_bad_user_config_names_file_key_and_problem(tmp_path, text, fragment):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(f)
    msg = str(info.value)
    assert str(f) in msg and fragment in msg


def test_vehicle_profile_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown vehicle"):
        load_vehicle("submarine")
    f = tmp_path / "v.toml"
    f.write_text((load_vehicle("ugv").source and open(load_vehicle("ugv").source).read())
                 .replace("mass_kg = 50.0", "mass_kg = \"heavy\""))
    with pytest.raises(ConfigError, match=r"\[vehicle\] mass_kg: expected float, got str"):
        load_vehicle(f)
    f.write_text("[vehicle]\nname='x'\nkind='air'\n")
    with pytest.raises(ConfigError, match="missing required key"):
        load_vehicle(f)
