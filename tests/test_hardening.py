"""Issue 11 (hardening): every bad input a clear one-line error before any work, no partial
results, bounded resources, one results contract.  CLI cases run ``python -m launcher_cli``
in a subprocess and check the exit code, the message and the output directory afterwards."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from launcher_cli.io.h5 import FORMAT_VERSION
from launcher_cli.physics.expressions import ExpressionError, compile_expression

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
LAUNCHER = str(CONFIGS / "launcher.yaml")
AVUM = str(CONFIGS / "avum.yaml")
FAST_MODES = ["--set", "analyses.modes.times_s=[0.0]",
              "--set", "analyses.modes.element_length_m=0.5"]


def lvdyn(*args: str, cwd: Path | None = None, umask: int | None = None,
          code: str | None = None) -> subprocess.CompletedProcess:
    """Run the CLI (or ``code`` before it, e.g. a patch) in a fresh interpreter."""
    pre = None if umask is None else (lambda: os.umask(umask))
    prog = [sys.executable, "-c", (code or "") + "\nfrom launcher_cli.cli import main\n"
            "import sys\nsys.argv[0] = 'lvdyn'\nmain()", *args]
    return subprocess.run(prog, capture_output=True, text=True, cwd=cwd, preexec_fn=pre,
                          check=False, timeout=600)


def one_line(r: subprocess.CompletedProcess, *needles: str) -> str:
    """The run printed exactly one line on stderr, no traceback, containing ``needles``."""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir()) if d.exists() else []


# --- 1. partial outputs, concurrency, interrupts -------------------------------------------

_INTERRUPT_IN_SECOND_PLOT = """
import launcher_cli.io.plots as P
_save, _n = P.save_figure, [0]
def save(*a, **k):
    _n[0] += 1
    if _n[0] == 2:
        raise KeyboardInterrupt
    return _save(*a, **k)
P.save_figure = save
import launcher_cli.io.modes_plots as M
M.save_figure = save
"""


def test_interrupt_while_plotting_exits_130_and_leaves_nothing(tmp_path):
    out = tmp_path / "new" / "out"
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, code=_INTERRUPT_IN_SECOND_PLOT)
    assert r.returncode == 130, r.stderr
    one_line(r, "interrupted")
    assert not (tmp_path / "new").exists(), "the directories the run created are removed"


@pytest.mark.parametrize("sig, rc, word", [(signal.SIGINT, 130, "interrupted"),
                                           (signal.SIGTERM, 143, "terminated")])
def test_signal_during_the_analysis_leaves_nothing(tmp_path, sig, rc, word):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("a file the user had there")
    # a shell that starts pytest in the background without job control leaves SIGINT ignored,
    # and Python then installs no KeyboardInterrupt handler: give the child the default one
    p = subprocess.Popen([sys.executable, "-m", "launcher_cli", "hopf", AVUM, "--out", str(out),
                          "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120     # a hang guard, not a timing assertion
    while not any(n.startswith(".hopf-locus.") for n in listing(out)):
        assert p.poll() is None and time.monotonic() < deadline, p.stderr.read()
        time.sleep(0.05)
    p.send_signal(sig)
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == rc, stderr
    assert stderr.strip().splitlines() == [f"{word}: no output written"]
    assert listing(out) == ["keep.txt"]


def test_concurrent_runs_into_one_directory(tmp_path):
    out = tmp_path / "shared"
    args = [sys.executable, "-m", "launcher_cli", "modes", AVUM, "--plot-format", "svg",
            "--out", str(out), "--quiet", *FAST_MODES]
    procs = [subprocess.Popen(args, stderr=subprocess.PIPE, text=True) for _ in range(4)]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, errs
    assert listing(out) == ["modes.h5", "modes_frequency.svg", "modes_shapes.svg"]


def test_save_figure_uses_unique_temporary_names(tmp_path, monkeypatch):
    from launcher_cli.io import plots

    seen = []
    real = plots.unique_temp_name

    def spy(p):
        seen.append(real(p))
        return seen[-1]

    monkeypatch.setattr(plots, "unique_temp_name", spy)
    for _ in range(2):
        fig, _ax = plots.new_figure()
        plots.save_figure(fig, tmp_path, "x", "y", "png")
    assert len(set(seen)) == 2 and listing(tmp_path) == ["x_y.png"]


# --- 2. the output directory is checked before any work ------------------------------------

@pytest.mark.parametrize("kind, needle", [("empty", "empty"), ("devnull", "not a directory"),
                                          ("file", "not a directory"),
                                          ("under_file", "not a directory")])
def test_bad_out_is_exit_2_before_the_analysis(tmp_path, kind, needle):
    f = tmp_path / "a_file"
    f.write_text("x")
    out = {"empty": "", "devnull": "/dev/null/x", "file": str(f),
           "under_file": str(f / "sub")}[kind]
    # the analysis would fail numerically (exit 1) if it ran: it must not start
    r = lvdyn("modes", AVUM, "--out", out, "--set", "analyses.modes.theory=timoshenko",
              "--set", "vehicle.upper_module.structure.shear_stiffness_N=null", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    one_line(r, "--out", needle)
    assert listing(tmp_path) == ["a_file"] and f.read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_out_is_exit_2(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    r = lvdyn("modes", AVUM, "--out", str(ro / "x"), *FAST_MODES)
    assert r.returncode == 2
    one_line(r, "not writable")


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


def test_show_on_a_file_without_provenance(tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f.attrs["filetype"] = "lvdyn/modes"
        f.attrs["format_version"] = "2.0"
    r = lvdyn("show", str(p))
    assert r.returncode == 2
    one_line(r, "no /provenance/config_yaml")


def test_show_on_missing_and_non_hdf5_files(tmp_path):
    r = lvdyn("show", str(tmp_path / "none.h5"))
    assert r.returncode == 2
    assert "HDF5" not in one_line(r, "file not found")
    (tmp_path / "t.h5").write_text("text")
    r = lvdyn("show", str(tmp_path / "t.h5"))
    assert r.returncode == 2
    one_line(r, "not an HDF5 file")


_BUG = """
import launcher_cli.analyses.modes as M
def run(loaded, progress=None):
    raise ValueError("an unexpected failure")
M.run = run
"""


def test_unexpected_exception_is_one_line_unless_debug(tmp_path):
    r = lvdyn("modes", AVUM, "--out", str(tmp_path / "o"), code=_BUG)
    assert r.returncode == 1
    one_line(r, "internal error", "ValueError", "an unexpected failure", "--debug")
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


# --- 7. the umask is honoured ----------------------------------------------------------------

@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o002, 0o664)])
def test_results_file_mode_follows_the_umask(tmp_path, umask, mode):
    out = tmp_path / "o"
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, umask=umask)
    assert r.returncode == 0, r.stderr
    for name in ("modes.h5", "modes_shapes.png", "modes_frequency.png"):
        assert stat.S_IMODE((out / name).stat().st_mode) == mode, name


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


# --- results contract ------------------------------------------------------------------------

def _groups(path: Path) -> list[str]:
    out = []
    with h5py.File(path) as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Group) and any(isinstance(v, h5py.Dataset)
                                                   for v in obj.values()):
                out.append("/" + name)
        f.visititems(visit)
    return out


def open_groups(path: Path) -> dict:
    """Every group of a results file through xarray + h5netcdf, as labelled arrays."""
    import xarray as xr

    out = {}
    for g in _groups(path):
        with xr.open_dataset(path, engine="h5netcdf", group=g, phony_dims="sort") as ds:
            out[g] = ds.load()
    return out


def test_modes_file_opens_as_labelled_arrays(tmp_path):
    assert lvdyn("modes", LAUNCHER, "--out", str(tmp_path), "--no-plots",
                 "--set", "analyses.modes.element_length_m=0.5").returncode == 0
    g = open_groups(tmp_path / "modes.h5")
    m = g["/modes"]
    assert m["frequency"].dims == ("time", "mode") and m["shape"].dims == ("time", "mode", "x")
    assert m["frequency"].attrs["units"] == "Hz"
    np.testing.assert_array_equal(m["mode"].values, np.arange(1, 5))
    assert g["/modes/stations/imu"]["slope"].dims == ("time", "mode")
    assert g["/modes/beam/0"]["EI"].dims == ("x",)
    assert all("phony" not in d for ds in g.values() for d in ds.dims)


def test_hopf_file_opens_as_labelled_arrays(tmp_path):
    assert lvdyn("hopf", AVUM, "--out", str(tmp_path), "--no-plots",
                 "--set", "analyses.hopf.grid=5", "--set", "analyses.hopf.seed_grid=5",
                 "--set", "analyses.hopf.simulation_points=200",
                 # a 20 s stretch of the drain-out (the layout, not the crossings, is checked)
                 "--set", "analyses.hopf.path=[{eps: [0.9, 0.9]}, "
                          "{eps: [0.9, 0.85], duration_s: 20.0}]").returncode == 0
    g = open_groups(tmp_path / "hopf-locus.h5")
    assert g["/hopf-locus/map"]["max_real"].dims == ("eps2", "eps1")
    assert g["/hopf-locus/locus"]["unstable_normal"].dims == ("point", "tank")
    assert g["/hopf-locus/path"]["max_real"].dims == ("time",)
    assert g["/hopf-locus/simulation"]["slosh_angle"].dims == ("time", "tank")
    assert all("phony" not in d for ds in g.values() for d in ds.dims)


USER = EXPR.replace("F2", "-x1").replace("    outputs: [x1]\n", "    outputs: [x1]\n"
                                           "    duration_s: 1.0\n"
                                           "    controller_actuator_model: false\n")


def test_sdre_results_contract(tmp_path):
    p = tmp_path / "u.yaml"
    p.write_text(USER)
    r = lvdyn("sdre-fos-sim", str(p), "--out", str(tmp_path / "o"), "--no-plots")
    assert r.returncode == 0, r.stderr
    h5 = tmp_path / "o" / "sdre-fos-sim.h5"
    with h5py.File(h5) as f:
        assert f.attrs["format_version"] == FORMAT_VERSION and "/sim" not in f

        def units(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "fi":
                assert obj.attrs["units"] != "SI", name

        f.visititems(units)
    g = open_groups(h5)
    assert list(g["/sdre-fos-sim"]["case"].values) == ["nominal", "aero_150", "aero_50"]
    assert g["/sdre-fos-sim/metrics"]["peak_control"].dims == ("case",)
    nominal = g["/sdre-fos-sim/cases/nominal/state"]
    assert nominal["x1"].dims == ("time",)
    assert g["/sdre-fos-sim/cases/nominal/fine_state"]["x1"].dims == ("fine_time",)
    assert g["/sdre-fos-sim/cases/nominal/gain/u"]["x2"].attrs["units"] == "rad"


def test_show_reads_the_old_layout(tmp_path):
    p = tmp_path / "old.h5"
    with h5py.File(p, "w") as f:
        f.attrs.update(filetype="lvdyn/sdre-fos-sim", format_version="1.0",
                       tool_version="0.1.0", created="2025-01-01T00:00:00+00:00", command="x")
        f.create_dataset("/provenance/config_yaml", data="a: 1\n", dtype=h5py.string_dtype())
        d = f.create_dataset("/sim/nominal/state", data=np.zeros((3, 2)))
        d.attrs["units"] = "SI"
    r = lvdyn("show", str(p))
    assert r.returncode == 0, r.stderr
    assert "format 1" in r.stdout and "/sim/nominal/state" in r.stdout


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
