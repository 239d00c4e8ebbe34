"""Config loading: every kind of bad input is an error naming file, key path and line."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from launcher_cli.config import load_config
from launcher_cli.errors import ConfigError


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(textwrap.dedent(text))
    return p


MINIMAL = """\
vehicle:
  name: beam
  upper_module:
    forward_station_m: 0.0
    length_m: 4.0
    diameter_m: 1.0
    dry_mass_kg: 400.0
    engine: {thrust_N: 1000.0, isp_s: 300.0}
    structure:
      station_m: [0.0, 4.0]
      mass_per_length_kg_m: [100.0, 100.0]
      EI_N_m2: [1.0e7, 1.0e7]
"""


def errors_of(path: Path, overrides=None) -> list[str]:
    with pytest.raises(ConfigError) as exc:
        load_config(path, overrides)
    return exc.value.problems


def test_shipped_configs_validate(configs):
    for p in sorted(configs.glob("*.yaml")):
        load_config(p)


def test_minimal_config_loads_and_defaults(tmp_path):
    cfg = load_config(write(tmp_path, "a.yaml", MINIMAL)).config
    assert cfg.analyses.modes.n_modes == 4
    assert cfg.vehicle.structural_damping_ratio == 0.005


def test_unknown_key_names_file_path_and_line(tmp_path):
    p = write(tmp_path, "a.yaml", MINIMAL.replace("    diameter_m: 1.0",
                                                  "    diameter_m: 1.0\n    diamter_m: 2.0"))
    (msg,) = errors_of(p)
    assert "a.yaml, line 7" in msg and "vehicle.upper_module.diamter_m" in msg
    assert "unknown key" in msg


def test_duplicate_key_is_an_error(tmp_path):
    p = write(tmp_path, "a.yaml", MINIMAL.replace("    length_m: 4.0",
                                                  "    length_m: 4.0\n    length_m: 5.0"))
    (msg,) = errors_of(p)
    assert "duplicate key" in msg and "line 6" in msg and "first given on line 5" in msg


def test_all_errors_are_reported_at_once(tmp_path):
    text = MINIMAL.replace("dry_mass_kg: 400.0", "dry_mass_kg: -3.0").replace(
        "length_m: 4.0", "length_m: four").replace("isp_s: 300.0", "isp_s: .inf")
    msgs = errors_of(write(tmp_path, "a.yaml", text))
    joined = "\n".join(msgs)
    assert len(msgs) == 3, joined
    assert "dry_mass_kg" in joined and "greater than 0" in joined
    assert "length_m" in joined and "valid number" in joined
    assert "isp_s" in joined and "finite" in joined


def test_exponent_without_dot_is_a_number(tmp_path):
    """PyYAML reads 1e7 as a string (yaml/pyyaml#173); we read it as a float."""
    p = write(tmp_path, "a.yaml", MINIMAL.replace("[1.0e7, 1.0e7]", "[1e7, 1E+7]"))
    assert load_config(p).config.vehicle.upper_module.structure.EI_N_m2 == [1e7, 1e7]


def test_stations_out_of_order(tmp_path):
    p = write(tmp_path, "a.yaml", MINIMAL.replace("station_m: [0.0, 4.0]",
                                                  "station_m: [4.0, 0.0]"))
    (msg,) = errors_of(p)
    assert "station_m" in msg and "increasing" in msg and "line 10" in msg


def test_zero_stiffness_and_negative_mass_per_length(tmp_path):
    p = write(tmp_path, "a.yaml", MINIMAL.replace("[1.0e7, 1.0e7]", "[0.0, 1.0e7]").replace(
        "[100.0, 100.0]", "[100.0, -1.0]"))
    msgs = errors_of(p)
    assert any("EI_N_m2" in m for m in msgs) and any("mass_per_length" in m for m in msgs)


def test_cg_outside_vehicle(tmp_path):
    p = write(tmp_path, "a.yaml", MINIMAL + "  payload: {mass_kg: 10.0, cg_station_m: 9.0}\n")
    (msg,) = errors_of(p)
    assert "payload" in msg and "outside the vehicle" in msg and "line 13" in msg


def test_declared_mass_must_match_structure(tmp_path):
    p = write(tmp_path, "a.yaml", MINIMAL.replace("dry_mass_kg: 400.0", "dry_mass_kg: 500.0"))
    (msg,) = errors_of(p)
    assert "400.0 kg but 500.0 kg is declared" in msg


def test_include_resolves_relative_and_reports_included_file_line(tmp_path):
    veh = MINIMAL.split("vehicle:\n", 1)[1]
    veh = textwrap.dedent(veh).replace("diameter_m: 1.0", "diameter_m: -1.0")
    write(tmp_path, "vehicles/v.yaml", veh)
    p = write(tmp_path, "m.yaml", "vehicle: vehicles/v.yaml\n")
    (msg,) = errors_of(p)
    assert "v.yaml, line 5" in msg and "diameter_m" in msg


def test_missing_include(tmp_path):
    p = write(tmp_path, "m.yaml", "vehicle: nowhere.yaml\n")
    (msg,) = errors_of(p)
    assert "nowhere.yaml" in msg and "does not exist" in msg and "line 1" in msg


def test_set_overrides_by_dotted_path(tmp_path):
    p = write(tmp_path, "a.yaml", MINIMAL)
    cfg = load_config(p, ["analyses.modes.n_modes=6",
                          "vehicle.upper_module.structure.EI_N_m2[1]=2e7"]).config
    assert cfg.analyses.modes.n_modes == 6
    assert cfg.vehicle.upper_module.structure.EI_N_m2 == [1e7, 2e7]
    (msg,) = errors_of(p, ["analyses.modes.n_mode=6"])
    assert "--set analyses.modes.n_mode=6" in msg and "unknown key" in msg


def test_bad_yaml_reports_line(tmp_path):
    p = write(tmp_path, "a.yaml", MINIMAL + "  broken: [1, 2\n")
    (msg,) = errors_of(p)
    assert "a.yaml, line" in msg and "not valid YAML" in msg


def test_parts_must_tile(tmp_path):
    text = MINIMAL + "  " + textwrap.dedent("""\
      stages:
        - name: s1
          forward_station_m: 4.5
          length_m: 2.0
          diameter_m: 1.0
          inert_mass_kg: 200.0
          propellant_mass_kg: 100.0
          motor: {isp_vac_s: 250.0, burn_time_s: 10.0}
          structure: {station_m: [4.5, 6.5], mass_per_length_kg_m: [100.0, 100.0],
                      EI_N_m2: [1.0e7, 1.0e7]}
    """).replace("\n", "\n  ").rstrip() + "\n"
    (msg,) = errors_of(write(tmp_path, "a.yaml", text))
    assert "leaves a gap" in msg and "'s1'" in msg
