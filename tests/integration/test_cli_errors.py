"""Bad input: one clear line naming the file, key or ``--set``, exit 2, before any work.

Every CLI case runs the CLI in a fresh interpreter (``python -c ... main()``, the
``lvdyn`` helper of tests/conftest.py) and checks the exit code and the one-line message.
The reference of each test is the contract in docs/errors.md (exit codes, "one line naming
the path/key", "nothing partial"); no numeric tolerance is involved (exit codes and messages
are exact), except where a test says so.

- bounded resources: a huge constant power in an expression, a YAML alias bomb and a mesh
  over the element limit are errors, not hangs; expression folding keeps values (the
  unfolded expression's value, exact).
- sizes: each bound of docs/errors.md's limits table, one past it, is exit 2 from
  ``validate`` naming the ``--set`` and the limit; ``--monte-carlo`` above 100,000 too.
  The 10 kHz rate bound is from a measurement (docs/errors.md), not asserted here (no timed
  assertions).
- seeds outside 0..2^32-1 (numpy's SeedSequence, scipy's RandomState) on the command line
  leave no partial campaign file; in the config they fail validate.
- messages, not tracebacks: overflowing values, too many modes, non-UTF-8 and binary
  configs, an unexpected exception (one line unless ``--debug``), a YAML syntax error (a
  line of the file), an include cycle, wrong types (strict), a negative ``--set`` index.
- ``--set`` is the location of what it set; a cross-field error names the ``--set`` that
  caused it (or only the file when no ``--set`` did).
- physical nonsense: each case of issue 25, exit 2, one line naming the ``--set``; the
  nearest legal value still validates.
- ``validate`` runs the run's checks; its output validates again, identically (exit 0, the
  same text, no warning) for each shipped config.
- a Python warning is one line without a source path; margins without stages names margins;
  validate and show do not wrap when piped; each subcommand's help has an example, its
  config section and the exit codes.
- final sweep (scripts/reliability_sweep.py): a usage error (a bad option value, a missing
  argument) is one line naming the option and the command's help, exit 2.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
import yaml

from launcher_cli.physics.expressions import ExpressionError, compile_expression

from ..conftest import AVUM, CONFIGS, FAST_MODES, LAUNCHER, listing, lvdyn, one_line

# --- 3. bounded resources -------------------------------------------------------------------

EXPR = """\
analyses:
  sdre_fos:
    plant:
      kind: expressions
      states: [x1, x2]
      inputs: [u]
      f: ["x2", "F2"]
      B: [["0"], ["1"]]
      A: [["0", "1"], ["-1", "0"]]
    initial_state: [0.3, 0.0]
    Q_diag: [10.0, 1.0]
    R: 1.0
    outputs: [x1]
"""


@pytest.mark.parametrize("command", ["validate", "sdre-fos-sim"])
def test_huge_constant_power_is_an_error_not_a_hang(tmp_path, command):
    p = tmp_path / "e.yaml"
    p.write_text(EXPR.replace("F2", "-x1 + 0*9**9**9"))
    r = lvdyn(command, str(p), "--out", str(tmp_path / "o")) if command != "validate" else \
        lvdyn(command, str(p))
    assert r.returncode == 2, r.stderr
    one_line(r, "analyses.sdre_fos.plant", "'9**9**9'", "not a finite number")
    assert not (tmp_path / "o").exists()


def test_expression_folding_keeps_values():
    f = compile_expression("q*2**3 + sin(pi/2) - 7 % 4", {"q"})
    assert f({"q": 1.5}) == 1.5 * 8 + 1.0 - 3.0
    assert compile_expression("q**9**9", {"q"})({"q": 1.0}) == 1.0   # float pow: no hang
    for bad in ("1/0 + q", "10**400 * q", "q + log(0)", "q" + " + q" * 400):
        with pytest.raises(ExpressionError):
            compile_expression(bad, {"q"})


def test_yaml_alias_bomb_is_capped(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):   # 10^9 values once expanded
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    p = tmp_path / "bomb.yaml"
    p.write_text("\n".join(lines) + "\nvehicle: *a8\n")
    r = lvdyn("validate", str(p))
    assert r.returncode == 2
    one_line(r, "bomb.yaml", "200,000 values", "alias")


@pytest.mark.parametrize("length", ["1e-6", "1e-4"])
def test_mesh_element_limit_is_named(tmp_path, length):
    for cmd in (["validate", LAUNCHER], ["modes", LAUNCHER, "--out", str(tmp_path / "o")]):
        r = lvdyn(*cmd, "--set", f"analyses.modes.element_length_m={length}")
        assert r.returncode == 2, r.stderr
        one_line(r, "--set analyses.modes.element_length_m", "limit of 20,000",
                 "use element_length_m >= 0.0016 m")
    assert not (tmp_path / "o").exists()


# --- 4. messages, not tracebacks ------------------------------------------------------------

def test_overflowing_stiffness_is_a_message_per_value(tmp_path):
    r = lvdyn("modes", LAUNCHER, "--out", str(tmp_path / "o"),
              "--set", "vehicle.stages.0.structure.EI_N_m2=[1e308, 1e308, 1e308]")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 3
    for i, line in enumerate(lines):
        assert f"vehicle.stages[0].structure.EI_N_m2[{i}]: 1e+308 is out of range" in line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("sets, needles", [
    (["vehicle.payload.mass_kg=1e308"], ["vehicle.payload.mass_kg", "out of range"]),
    (["analyses.modes.n_modes=20", "analyses.modes.element_length_m=100"],
     ["analyses.modes.n_modes = 20", "elastic modes", "reduce n_modes"]),
])
def test_overflow_and_too_many_modes_are_messages(tmp_path, sets, needles):
    args = ["modes", LAUNCHER, "--out", str(tmp_path / "o")]
    for s in sets:
        args += ["--set", s]
    r = lvdyn(*args)
    assert r.returncode == 2, r.stderr
    one_line(r, *needles)
    assert not (tmp_path / "o").exists()


def test_non_utf8_and_binary_configs(tmp_path):
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"vehicle:\n  name: caf\xe9\n")
    r = lvdyn("validate", str(latin))
    assert r.returncode == 2
    one_line(r, "latin.yaml, line 2", "not UTF-8")
    binary = tmp_path / "results.h5"
    binary.write_bytes(b"\x89HDF\r\n\x1a\n\0\0\0\0")
    r = lvdyn("validate", str(binary))
    assert r.returncode == 2
    one_line(r, "binary file")


_BUG = """
import launcher_cli.analyses.modes as M
def run(loaded, progress=None):
    raise ValueError("an unexpected failure")
M.run = run
"""


def test_unexpected_exception_is_one_line_unless_debug(tmp_path):
    r = lvdyn("modes", AVUM, "--out", str(tmp_path / "o"), code=_BUG)
    assert r.returncode == 1
    one_line(r, "internal error", "ValueError", "an unexpected failure", "--debug",
             bug=True)
    r = lvdyn("--debug", "modes", AVUM, "--out", str(tmp_path / "o"), code=_BUG)
    assert r.returncode == 1 and "Traceback" in r.stderr
    assert not (tmp_path / "o").exists()


# --- 5. --set is the location of what it set ------------------------------------------------

@pytest.mark.parametrize("config, setting, needle", [
    (LAUNCHER, "analyses.modes.times_s=[-5.0]", "analyses.modes.times_s[0]"),
    (LAUNCHER, "analyses.modez.n_modes=3", "analyses.modez: unknown key"),
    (AVUM, "analyses.hopf.path.1.eps=[1.2, 0.0]", "analyses.hopf.path[1].eps: epsilon 1.2"),
])
def test_set_errors_name_the_set(config, setting, needle):
    r = lvdyn("validate", config, "--set", setting)
    assert r.returncode == 2
    line = one_line(r, needle)
    assert line.startswith(f"config error: --set {setting}: "), line


# --- 6. no wrapping when piped --------------------------------------------------------------

def test_validate_and_show_do_not_wrap_when_piped(tmp_path):
    name = "a vehicle with a long name " * 8
    r = lvdyn("validate", AVUM, "--set", f"vehicle.name={name.strip()}")
    assert r.returncode == 0
    assert yaml.safe_load(r.stdout)["vehicle"]["name"] == name.strip()
    assert any(len(line) > 150 for line in r.stdout.splitlines())
    out = tmp_path / "o"
    assert lvdyn("modes", AVUM, "--out", str(out), "--no-plots", *FAST_MODES).returncode == 0
    r = lvdyn("show", str(out / "modes.h5"))
    line = next(x for x in r.stdout.splitlines() if "/stations/lateral_jets/displacement" in x)
    assert "[1]" in line and "mode displacement at lateral_jets" in line


# --- 8. strict types --------------------------------------------------------------------------

@pytest.mark.parametrize("setting, needle", [
    ("analyses.modes.n_modes=true", "n_modes: Input should be a valid integer (got true"),
    ("analyses.modes.element_length_m='0.05'", "valid number (got '0.05', a string)"),
])
def test_wrong_types_are_errors(setting, needle):
    r = lvdyn("validate", LAUNCHER, "--set", setting)
    assert r.returncode == 2
    one_line(r, needle)


# --- 9. validate runs the run's checks ------------------------------------------------------

def test_validate_rejects_what_the_run_rejects(tmp_path):
    p = tmp_path / "e.yaml"
    p.write_text(EXPR.replace("F2", "__import__('os')"))
    r = lvdyn("validate", str(p))
    assert r.returncode == 2
    one_line(r, "calling '__import__' is not allowed")
    r = lvdyn("validate", AVUM, "--set", "analyses.hopf.path.1.duration_s=0")
    assert r.returncode == 2
    one_line(r, "analyses.hopf.path[1].duration_s", "positive duration_s")


# --- 10. minor ------------------------------------------------------------------------------

def test_include_cycle_is_named(tmp_path):
    (tmp_path / "a.yaml").write_text("vehicle: b.yaml\n")
    (tmp_path / "b.yaml").write_text("name: a.yaml\n")
    r = lvdyn("validate", str(tmp_path / "a.yaml"))
    assert r.returncode == 2
    one_line(r, "include cycle: a.yaml -> b.yaml -> a.yaml")


def test_negative_set_index():
    r = lvdyn("validate", LAUNCHER, "--set", "vehicle.stages.-1.name=x")
    assert r.returncode == 2
    one_line(r, "index -1", "count from 0")


def test_bad_thrust_table_is_one_error():
    r = lvdyn("validate", LAUNCHER, "--set",
              "vehicle.stages.0.motor.thrust_vac_N.time_s=[0, 5, 3, 10, 20, 30, 40, 50]")
    assert r.returncode == 2
    one_line(r, "monotonic in time")


def test_yaml_syntax_error_names_a_line_of_the_file(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("analyses:\n  modes: {times_s: [0.0, 1.0\n")
    r = lvdyn("validate", str(p))
    assert r.returncode == 2
    one_line(r, "s.yaml, line 2", "not valid YAML")


def test_config_error_does_not_import_the_analysis_or_plotting(tmp_path):
    code = "import atexit, sys\natexit.register(lambda: print(sorted(m for m in sys.modules " \
           "if m.split('.')[0] in ('matplotlib', 'scipy', 'numba'))))"
    r = lvdyn("modes", AVUM, "--out", str(tmp_path), "--set", "analyses.modes.n_modes=0",
              code=code)
    assert r.returncode == 2
    assert r.stdout.strip() == "[]", r.stdout


def test_subcommand_help_has_example_config_section_and_exit_codes():
    r = subprocess.run([sys.executable, "-m", "launcher_cli", "modes", "--help"],
                       capture_output=True, text=True, check=False,
                       env={**os.environ, "COLUMNS": "200"})
    assert r.returncode == 0
    for needle in ("Example: lvdyn modes configs/launcher.yaml", "Config section: analyses.modes",
                   "Exit codes: 0 success", "[default: results/<config stem>]"):
        assert needle in r.stdout, needle


def test_hopf_upper_composite_check_uses_the_configured_stage_names(tmp_path):
    """At t = 10 s stage 1 still burns; with stages renamed the check must still see it."""
    tree = yaml.safe_load((CONFIGS / "vehicles" / "small_solid.yaml").read_text())
    assert [s["name"] for s in tree["stages"]] == ["stage1", "stage2", "stage3"]
    text = (CONFIGS / "vehicles" / "small_solid.yaml").read_text()
    for k, new in enumerate(["P80", "Z23", "Z9"], start=1):
        text = text.replace(f"stage{k}", new)
    (tmp_path / "v.yaml").write_text(text)
    (tmp_path / "avum_module.yaml").write_text(
        (CONFIGS / "vehicles" / "avum_module.yaml").read_text())
    (tmp_path / "m.yaml").write_text(textwrap.dedent("""\
        vehicle: v.yaml
        analyses:
          hopf: {time_s: 10.0}
        """))
    r = lvdyn("validate", str(tmp_path / "m.yaml"))
    assert r.returncode == 2, r.stdout[-500:]
    one_line(r, "analyses.hopf.time_s = 10.0 s", "P80", "still attached")


# --- class 3: every size a user sets is bounded, checked in validate, the limit named -------

SDRE = str(CONFIGS / "sdre_benchmark.yaml")


@pytest.mark.parametrize("config, key, value, limit", [
    (LAUNCHER, "vehicle.autopilot.sample_rate_hz", "1e9", "10000"),
    (AVUM, "analyses.hopf.max_points", "100000000", "100000"),
    (AVUM, "analyses.hopf.simulation_points", "100000000", "1000000"),
    (LAUNCHER, "analyses.trajectory.output_interval_s", "1e-6", "0.01"),
    (LAUNCHER, "analyses.trajectory.max_step_s", "1e-9", "0.001"),
    (LAUNCHER, "analyses.trajectory.flight_condition_interval_s", "1e-3", "0.5"),
    (LAUNCHER, "analyses.modes.times_s", "[" + ", ".join(str(i) for i in range(501)) + "]",
     "500"),
    (LAUNCHER, "analyses.margins.times_s",
     "[" + ", ".join(str(i) for i in range(501)) + "]", "500"),
    (SDRE, "analyses.sdre_fos.duration_s", "1e5", "2,000,000"),
    # found by the final sweep: the flexible ascent's sizes and the slice spacing were open
    (LAUNCHER, "analyses.trajectory.flexible.n_modes", "100000", "20"),
    (LAUNCHER, "analyses.trajectory.flexible.steps_per_sample", "1000000000", "1000"),
    (LAUNCHER, "analyses.trajectory.flexible.mode_interval_s", "1e-9", "0.5"),
    (LAUNCHER, "analyses.trajectory.flexible.element_length_m", "1e-6", "0.01"),
    (LAUNCHER, "analyses.margins.slice_spacing_s", "1e-9", "0.25"),
])
def test_validate_refuses_a_size_beyond_its_limit(config, key, value, limit):
    r = lvdyn("validate", config, "--set", f"{key}={value}")
    assert r.returncode == 2, r.stderr
    one_line(r, f"--set {key}=", limit)
    assert r.stdout == ""


# found by the final sweep: a time beyond the flight passed validate (margins refused it only
# after flying the ascent; modes ran it at the final mass).  One static rule now: the flight
# conditions end at the last solid burn-out (333 s), the modes model's mass timeline at the
# last separation (343 s); validate and the run refuse the same times.
@pytest.mark.parametrize("key, value, end", [
    ("analyses.modes.times_s", "[1e6]", "343"),
    ("analyses.modes.times_s", "[343.5]", "343"),
    ("analyses.margins.times_s", "[1e6]", "333"),
    ("analyses.margins.times_s", "[50.0, 333.5]", "333"),
    ("analyses.margins.plot_times_s", "[400.0]", "333"),
    ("analyses.filter_opt.times_s", "[400.0]", "333"),
    ("analyses.trajectory.flight_condition_times_s", "[340.0]", "333"),
])
def test_validate_refuses_a_time_beyond_the_model_it_selects(key, value, end):
    r = lvdyn("validate", LAUNCHER, "--set", f"{key}={value}")
    assert r.returncode == 2, r.stderr
    one_line(r, f"--set {key}=", f"from 0 to {end} s")
    assert r.stdout == ""


@pytest.mark.parametrize("key, value", [("analyses.modes.times_s", "[343.0]"),
                                        ("analyses.margins.times_s", "[333.0]")])
def test_validate_accepts_the_last_time_of_the_model(key, value):
    r = lvdyn("validate", LAUNCHER, "--set", f"{key}={value}")
    assert r.returncode == 0, r.stderr


def test_modes_run_refuses_the_time_validate_refuses(tmp_path):
    out = tmp_path / "o"
    r = lvdyn("modes", LAUNCHER, "--set", "analyses.modes.times_s=[1e6]", "--out", str(out))
    assert r.returncode == 2, r.stderr
    one_line(r, "analyses.modes.times_s", "from 0 to 343 s")
    assert listing(out) == []


def test_monte_carlo_option_is_capped_like_the_config_key(tmp_path):
    out = tmp_path / "o"
    r = lvdyn("margins", LAUNCHER, "--monte-carlo", "1000000000000", "--out", str(out))
    assert r.returncode == 2
    assert "--monte-carlo" in r.stderr and "100000" in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


# --- class 4: bad input is exit 2 before the work, not an internal error ---------------------

@pytest.mark.parametrize("command", ["margins", "trajectory", "sdre-fos-sim"])
@pytest.mark.parametrize("seed", ["-5", str(2**32)])
def test_campaign_seed_out_of_range_is_refused_before_any_file(tmp_path, command, seed):
    out = tmp_path / "o"
    config = SDRE if command == "sdre-fos-sim" else LAUNCHER
    r = lvdyn(command, config, "--monte-carlo", "2", "--seed", seed, "--workers", "1",
              "--out", str(out))
    assert r.returncode == 2, r.stderr
    one_line(r, f"--seed {seed}", "4,294,967,295")
    assert listing(out) == [], "no partial campaign file blocks a rerun"


@pytest.mark.parametrize("key", ["analyses.margins.seed", "analyses.filter_opt.seed",
                                 "analyses.sdre_fos.seed"])
def test_config_seed_out_of_range_fails_validate(key):
    config = SDRE if "sdre" in key else LAUNCHER
    r = lvdyn("validate", config, "--set", f"{key}=-1")
    assert r.returncode == 2, r.stderr
    one_line(r, f"--set {key}=-1", "greater than or equal to 0")


def test_sdre_duration_before_the_last_command_step_fails_validate():
    r = lvdyn("validate", SDRE, "--set", "analyses.sdre_fos.duration_s=0.5")
    assert r.returncode == 2, r.stderr
    one_line(r, "duration_s = 0.5 s", "last command step")


# --- class 5: physical nonsense is exit 2 naming the key -------------------------------------

_FP = ("analyses.margins.flight_points={time_s: [10.0, 20.0], velocity_m_s: [300.0, 534.0], "
       "dynamic_pressure_Pa: [1.0e4, 2.0e4], mach: [0.9, %s]}")


@pytest.mark.parametrize("config, sets, needle", [
    (LAUNCHER, ["vehicle.dispersions.slosh_mass.range_fraction=2.0"], "less than 1"),
    (LAUNCHER, ["vehicle.dispersions.mass={kind: truncated_normal, sigma_fraction: 0.5, "
                "truncation_sigmas: 3.0}"], "below 1"),
    (LAUNCHER, ["analyses.margins.requirements.phase_margin_deg=-30"], "greater than or equal"),
    (LAUNCHER, ["analyses.margins.requirements.rigid_gain_margin_db=-6"],
     "greater than or equal"),
    (LAUNCHER, ["analyses.margins.requirements.mode_peak_gain_db=6"], "less than or equal"),
    (LAUNCHER, ["mission.target_orbit.apogee_altitude_m=300000.0"], "below perigee"),
    (LAUNCHER, ["vehicle.stages[1].propellant_mass_kg=0"], "greater than 0"),
    (LAUNCHER, ["vehicle.sensors.imu.blend.weight[0]=2.0"], "less than or equal to 1"),
    (LAUNCHER, ["vehicle.structural_damping_ratio=5"], "less than 1"),
    (LAUNCHER, ["vehicle.effectors.grid_fins.count=3"], "multiple of 2"),
    (LAUNCHER, [_FP % "50.0"], "speed of sound"),
    (LAUNCHER, ["mission.guidance.pitch_rate_bounds_deg_s=[0.1, -0.6]"], "x_l = 0.1 >= x_u"),
    (LAUNCHER, ["analyses.filter_opt.frequency_bounds_rad_s=[200.0, 5.0]"],
     "x_l = 200.0 > x_u = 5.0"),
    (LAUNCHER, ["analyses.filter_opt.gain_bounds_factor=[2.0, 0.5]"], "x_l = 2.0 > x_u"),
    (AVUM, ["analyses.hopf.path=[{eps: [0.9, 0.9]}, {eps: [0.9, 0.2]}, {eps: [0.9, 0.6]}]"],
     "never refills"),
])
def test_physical_nonsense_is_refused_naming_the_key(config, sets, needle):
    args = [a for s in sets for a in ("--set", s)]
    r = lvdyn("validate", config, *args)
    assert r.returncode == 2, r.stderr
    key = sets[-1].split("=", 1)[0]
    one_line(r, f"--set {key}=", needle)


def test_a_consistent_flight_point_table_still_validates():
    r = lvdyn("validate", LAUNCHER, "--set", _FP % "1.6",
              "--set", "analyses.margins.times_s=[15.0]")
    assert r.returncode == 0, r.stderr


def test_overlapping_tanks_are_refused():
    # the shipped tanks: oxidiser 6.12..6.4 m, fuel 5.6..5.9 m; move the fuel's bottom into
    # the oxidiser
    r = lvdyn("validate", AVUM, "--set", "vehicle.upper_module.tanks[1].bottom_station_m=6.2")
    assert r.returncode == 2, r.stderr
    one_line(r, "overlaps tank", "--set vehicle.upper_module.tanks[1].bottom_station_m=6.2")


# --- class 6: a cross-field error names the --set that caused it -----------------------------

@pytest.mark.parametrize("setting, needle", [
    ("vehicle.aerodynamics.mach[2]=0.5", "mach must be strictly increasing"),
    ("vehicle.stages[0].grain.aft_station_m=40", "must lie in the stage"),
    ("vehicle.dispersion_correlations=[{a: mass, b: normal_force_slope, rho: 0.9}, "
     "{a: mass, b: control_effectiveness, rho: 0.9}, "
     "{a: normal_force_slope, b: control_effectiveness, rho: -0.9}]", "not positive definite"),
    ("vehicle.dispersion_correlations=[{a: mass, b: nosuch, rho: 0.5}]", "'nosuch'"),
    ("vehicle.autopilot.gains.time_s[3]=25.0", "time_s must be strictly increasing"),
])
def test_cross_field_error_names_the_set(setting, needle):
    r = lvdyn("validate", LAUNCHER, "--set", setting)
    assert r.returncode == 2, r.stderr
    one_line(r, f"--set {setting}", needle)


def test_cross_field_error_without_a_set_names_only_the_file(tmp_path):
    """The unsorted Mach table is in the file; a --set elsewhere is not named."""
    import shutil

    shutil.copytree(CONFIGS / "vehicles", tmp_path / "vehicles")   # with its includes
    vehicle = tmp_path / "vehicles" / "small_solid.yaml"
    vehicle.write_text((CONFIGS / "vehicles" / "small_solid.yaml").read_text().replace(
        "[0.0, 0.8, 1.1, 2.0, 3.5, 5.0]", "[0.0, 0.8, 0.5, 2.0, 3.5, 5.0]"))
    cfg = tmp_path / "c.yaml"
    cfg.write_text((CONFIGS / "launcher.yaml").read_text())
    r = lvdyn("validate", str(cfg), "--set", "vehicle.autopilot.sample_rate_hz=40.0")
    assert r.returncode == 2, r.stderr
    line = one_line(r, str(vehicle), "mach must be strictly increasing")
    assert "--set" not in line


# --- class 9: validate's output reads back, identically --------------------------------------

@pytest.mark.parametrize("config", sorted(p.name for p in CONFIGS.glob("*.yaml")))
def test_resolved_config_validates_again_identically(tmp_path, config):
    first = lvdyn("validate", str(CONFIGS / config))
    assert first.returncode == 0, first.stderr
    resolved = tmp_path / "resolved.yaml"
    resolved.write_text(first.stdout)
    again = lvdyn("validate", str(resolved))
    assert again.returncode == 0, again.stderr
    assert again.stdout == first.stdout
    assert again.stderr == first.stderr == "", "no warning either way"


def test_launcher_plant_still_refuses_an_actuator_of_its_own():
    """The resolved config's default actuator reads back; a changed one is still refused."""
    r = lvdyn("validate", LAUNCHER, "--set",
              "analyses.sdre_fos.actuator.max_rate_deg_s=100.0")
    assert r.returncode == 2, r.stderr
    one_line(r, "the launcher's actuator is the vehicle's")


def test_a_python_warning_is_one_line_without_a_source_path(tmp_path):
    patch = ("import warnings, launcher_cli.analyses.modes as M\n_run = M.run\n"
             "def run(*a, **k):\n"
             "    warnings.warn('overflow encountered in multiply', RuntimeWarning)\n"
             "    return _run(*a, **k)\nM.run = run")
    r = lvdyn("modes", AVUM, "--out", str(tmp_path / "o"), *FAST_MODES, "--no-plots", "-q",
              code=patch)
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip() == ("warning: overflow encountered in multiply "
                                "(RuntimeWarning)")


def test_margins_without_stages_names_margins_not_trajectory(tmp_path):
    r = lvdyn("margins", AVUM, "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r.stderr
    line = one_line(r, "analyses.margins", "flight_points")
    assert "'lvdyn trajectory'" not in line


# --- final sweep (scripts/reliability_sweep.py) ---------------------------------------------

@pytest.mark.parametrize("args, needles", [
    (["margins", LAUNCHER, "--monte-carlo", "1000000000000"], ["'--monte-carlo'", "100000"]),
    (["margins", LAUNCHER, "--seed", "1e23", "--monte-carlo", "2"], ["'--seed'"]),
    (["modes", AVUM, "--plot-format", "jpg"], ["'--plot-format'", "'jpg'"]),
    (["validate"], ["Missing argument"]),
])
def test_a_usage_error_is_one_line(args, needles):
    """A bad option value, an unknown option or a missing argument: one line naming it and
    the command's help, exit 2 (it was typer's six-line box, the number wrapped)."""
    r = lvdyn(*args)
    assert r.returncode == 2, r.stderr
    one_line(r, f"usage error: lvdyn {args[0]}:", *needles, f"'lvdyn {args[0]} --help'")


@pytest.mark.parametrize("option, value, limit", [("--workers", "100000000", "256"),
                                                  ("--verify", "10000000", "1000000")])
def test_campaign_and_verify_options_are_bounded(tmp_path, option, value, limit):
    """--workers had no bound (10^8 local processes: no answer in 120 s); --verify's bound
    was reported as a --set the user never typed."""
    extra = ["--monte-carlo", "2"] if option == "--workers" else []
    r = lvdyn("margins", LAUNCHER, "--out", str(tmp_path / "o"), *extra, option, value)
    assert r.returncode == 2, r.stderr
    one_line(r, f"'{option}'", limit)
    assert not (tmp_path / "o").exists()


def test_a_set_value_that_is_not_yaml_is_one_line():
    r = lvdyn("validate", AVUM, "--set", "analyses.modes.times_s=[1,")
    assert r.returncode == 2
    one_line(r, "--set 'analyses.modes.times_s=[1,'", "not valid YAML", "column 4")
