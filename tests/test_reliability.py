"""Issue 25 (reliability, second round): never damage what the user did not ask to write,
survive a full disk, bound every size, refuse bad input before the work.

Every case runs the CLI in a fresh interpreter (``python -c ... main()``) and checks the
exit code, the one-line message and what is left on disk.  The reference of each test is the
contract in docs/errors.md (exit codes, "one line naming the path/key", "nothing partial");
no numeric tolerance is involved (exit codes and messages are exact), except where a test
says so.

- special output files (class 1): a FIFO, a character device (``os.mknod``), a symbolic
  link and a directory given as ``report --out/--summary`` or lying where a run writes its
  results are refused with exit 2, and are left as they were (``os.lstat`` mode unchanged).
- a full disk (class 2): a 12 KiB tmpfs (``mount -t tmpfs``, root only: skipped with the
  reason otherwise) holds no modes results file: exit 1, one line naming
  ``OUT/modes.h5`` and "No space left on device", the output directory left empty; an
  ENOSPC from the plotting library (patched in) the same way; any other OSError stays an
  internal error.
- sizes (class 3): each bound of docs/errors.md's limits table, one past it, is exit 2
  from ``validate`` naming the ``--set`` and the limit; ``--monte-carlo`` above 100,000 too.
  The 10 kHz rate bound is from a measurement (docs/errors.md), not asserted here (no timed
  assertions).
- bad input (class 4): seeds outside 0..2^32-1 (numpy's SeedSequence, scipy's RandomState)
  on the command line leave no partial campaign file; in the config they fail validate;
  a truncated HDF5 file, one tagged lvdyn/trajectory without its group, a stored config
  that is not YAML and a non-increasing time are exit 2 naming the file, from a real
  trajectory file of the shipped launcher damaged in the test.
- physical nonsense (class 5) and cross-field blame (class 6): each case of the issue,
  exit 2, one line naming the ``--set`` (or only the file when no ``--set`` caused it);
  the nearest legal value still validates.
- provenance (class 7): two copies of one results file differing by ``resumed`` and
  ``tool_version`` compare equal (exit 0, listed), a real attribute change exits 4; a
  SIGKILLed run's stage is removed by the next run once old (``os.utime``), a young one
  and a live process's are kept.
- report (class 8): a format-99 copy, a copy without provenance and a truncated trajectory
  file are three named failures in the summary JSON and on the page, with no verdicts.
- round trip (class 9): ``validate`` of each shipped config, then of its output: exit 0,
  the same text, no warning.
- smaller (class 10): stale plots removed and nothing else; SIGTERM while planning is
  "terminated" (143); a warning is one line; margins without stages names margins.
"""

from __future__ import annotations

import errno
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
LAUNCHER = str(CONFIGS / "launcher.yaml")
AVUM = str(CONFIGS / "avum.yaml")
FAST_MODES = ["--set", "analyses.modes.times_s=[0.0]",
              "--set", "analyses.modes.element_length_m=0.5"]
ROOT_ONLY = pytest.mark.skipif(os.geteuid() != 0, reason="device nodes and mounts need root")


def lvdyn(*args: str, cwd: Path | None = None, code: str | None = None
          ) -> subprocess.CompletedProcess:
    """Run the CLI (or ``code`` before it, e.g. a patch) in a fresh interpreter."""
    prog = [sys.executable, "-c", (code or "") + "\nfrom launcher_cli.cli import main\n"
            "import sys\nsys.argv[0] = 'lvdyn'\nmain()", *args]
    return subprocess.run(prog, capture_output=True, text=True, cwd=cwd, check=False,
                          timeout=600)


def one_line(r: subprocess.CompletedProcess, *needles: str) -> str:
    """The run printed exactly one line on stderr, no traceback, containing ``needles``."""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr and "this is a bug" not in r.stderr, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir()) if d.exists() else []


# --- class 1: outputs never replace special files ------------------------------------------

def _special(tmp_path: Path, kind: str) -> Path:
    p = tmp_path / f"special-{kind}"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "device":
        if os.geteuid() != 0:
            pytest.skip("a device node needs root (os.mknod)")
        os.mknod(p, 0o644 | stat.S_IFCHR, os.makedev(1, 3))     # the same node as /dev/null
    elif kind == "symlink":
        target = tmp_path / "precious.txt"
        target.write_text("keep me\n")
        p.symlink_to(target)
    elif kind == "directory":
        p.mkdir()
    return p


@pytest.mark.parametrize("kind, word", [("fifo", "FIFO"), ("device", "character device"),
                                        ("symlink", "symbolic link"),
                                        ("directory", "directory")])
@pytest.mark.parametrize("option", ["--summary", "--out"])
def test_report_refuses_a_special_output_file(tmp_path, kind, word, option):
    res = tmp_path / "results"
    res.mkdir()
    p = _special(tmp_path, kind)
    before = os.lstat(p)
    r = lvdyn("report", str(res), option, str(p))
    assert r.returncode == 2, r.stderr
    one_line(r, option, str(p), word)
    after = os.lstat(p)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino), "left as it was"
    assert listing(res) == [], "no page was written either"
    if kind == "symlink":
        assert (tmp_path / "precious.txt").read_text() == "keep me\n"


@pytest.mark.parametrize("kind, word", [("fifo", "FIFO"), ("device", "character device"),
                                        ("symlink", "symbolic link")])
@pytest.mark.parametrize("name", ["modes.h5", "modes_shapes.png"])
def test_run_refuses_a_special_file_where_it_writes_before_any_work(tmp_path, kind, word,
                                                                    name):
    out = tmp_path / "out"
    out.mkdir()
    p = _special(tmp_path, kind)
    os.rename(p, out / name)
    before = os.lstat(out / name)
    # a patch that fails the run if the analysis is even started: the check comes first
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES,
              code="import launcher_cli.analyses.modes as M\n"
                   "def run(*a, **k): raise SystemExit('the analysis ran')\nM.run = run")
    assert r.returncode == 2, r.stderr
    one_line(r, str(out / name), word)
    assert listing(out) == [name]
    after = os.lstat(out / name)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)


def test_a_special_file_made_during_the_run_is_not_replaced(tmp_path):
    """The commit checks again: a FIFO made where a plot goes while the run computed is
    refused (exit 2), and none of the run's files is renamed into place."""
    out = tmp_path / "out"
    patch = ("import os, launcher_cli.analyses.modes as M\n_run = M.run\n"
             f"def run(*a, **k):\n    os.mkfifo({str(out / 'modes.h5')!r})\n"
             "    return _run(*a, **k)\nM.run = run")
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, "--no-plots", code=patch)
    assert r.returncode == 2, r.stderr
    one_line(r, str(out / "modes.h5"), "FIFO")
    assert listing(out) == ["modes.h5"]
    assert stat.S_ISFIFO(os.lstat(out / "modes.h5").st_mode)


# --- class 2: a full disk is one line naming the path, exit 1 -------------------------------

@pytest.fixture
def full_disk(tmp_path):
    """A 12 KiB tmpfs: too small for any results file."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=12k", "tmpfs", str(mnt)],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        pytest.skip(f"mount -t tmpfs is not permitted here: {r.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


@ROOT_ONLY
def test_full_disk_during_a_plain_run_names_the_results_file(full_disk):
    out = full_disk / "out"
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, "--no-plots")
    assert r.returncode == 1, r.stderr
    one_line(r, "analysis failed", str(out / "modes.h5"), os.strerror(errno.ENOSPC))
    assert listing(full_disk) == [], "the stage and the directory it created are removed"


def test_disk_error_while_plotting_is_one_line(tmp_path):
    out = tmp_path / "out"
    patch = ("import errno, os, matplotlib.figure as F\n"
             "def save(self, fh, *a, **k):\n"
             "    raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))\n"
             "F.Figure.savefig = save")
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, code=patch)
    assert r.returncode == 1, r.stderr
    line = one_line(r, "analysis failed", os.strerror(errno.EDQUOT), str(out))
    assert ".tmp" not in line, "the final path is named, not the temporary one"
    assert not out.exists()


def test_an_unrelated_oserror_is_still_an_internal_error(tmp_path):
    """Only the disk's errors are mapped: any other OSError stays a reported bug."""
    patch = ("import launcher_cli.analyses.modes as M\n"
             "def run(*a, **k): raise OSError(22, 'Invalid argument')\nM.run = run")
    r = lvdyn("modes", AVUM, "--out", str(tmp_path / "o"), *FAST_MODES, code=patch)
    assert r.returncode == 1
    assert "internal error" in r.stderr and "Traceback" not in r.stderr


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
])
def test_validate_refuses_a_size_beyond_its_limit(config, key, value, limit):
    r = lvdyn("validate", config, "--set", f"{key}={value}")
    assert r.returncode == 2, r.stderr
    one_line(r, f"--set {key}=", limit)
    assert r.stdout == ""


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


@pytest.fixture(scope="module")
def trajectory_file(tmp_path_factory):
    """A real trajectory results file of the shipped launcher (coarse output)."""
    out = tmp_path_factory.mktemp("traj")
    r = lvdyn("trajectory", LAUNCHER, "--out", str(out), "--no-plots", "-q",
              "--set", "analyses.trajectory.output_interval_s=2.0")
    assert r.returncode == 0, r.stderr
    return out / "trajectory.h5"


def _truncated(src: Path, dst: Path) -> None:
    dst.write_bytes(src.read_bytes()[: src.stat().st_size // 2])


def _without_group(src: Path, dst: Path) -> None:
    import h5py

    with h5py.File(dst, "w") as f:
        f.attrs["filetype"] = "lvdyn/trajectory"
        f.attrs["format_version"] = "2.0"
        f.create_dataset("/provenance/config_yaml", data="vehicle: {}\n",
                         dtype=h5py.string_dtype())


def _bad_stored_config(src: Path, dst: Path) -> None:
    import shutil

    import h5py

    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        del f["/provenance/config_yaml"]
        f.create_dataset("/provenance/config_yaml", data="vehicle: [unclosed\n",
                         dtype=h5py.string_dtype())


def _time_not_increasing(src: Path, dst: Path) -> None:
    import shutil

    import h5py

    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        t = f["/trajectory/time"]
        t[3] = t[2]


@pytest.mark.parametrize("make, needles", [
    (_truncated, ["truncated or corrupted"]),
    (_without_group, ["tagged 'lvdyn/trajectory'", "/trajectory/time"]),
    (_bad_stored_config, ["stored config", "not valid YAML"]),
    (_time_not_increasing, ["/trajectory/time is not increasing"]),
])
def test_a_damaged_trajectory_file_is_bad_input(tmp_path, trajectory_file, make, needles):
    bad = tmp_path / "trajectory.h5"
    make(trajectory_file, bad)
    out = tmp_path / "o"
    r = lvdyn("margins", LAUNCHER, "--trajectory", str(bad), "--out", str(out),
              "--no-plots", "--set", "analyses.margins.times_s=[50.0]",
              "--set", "analyses.margins.vertices=false")
    assert r.returncode == 2, r.stderr
    one_line(r, str(bad), *needles)
    assert listing(out) == []


def test_show_names_a_truncated_file_as_truncated(tmp_path, trajectory_file):
    bad = tmp_path / "trajectory.h5"
    _truncated(trajectory_file, bad)
    r = lvdyn("show", str(bad))
    assert r.returncode == 2
    one_line(r, str(bad), "truncated or corrupted")
    r = lvdyn("show", str(tmp_path))                  # a directory: not HDF5 at all
    assert r.returncode == 2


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


# --- class 7: campaign and run faults ---------------------------------------------------------

def _modes_file(tmp_path: Path, name: str) -> Path:
    out = tmp_path / name
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, "--no-plots", "-q")
    assert r.returncode == 0, r.stderr
    return out / "modes.h5"


def test_compare_lists_provenance_only_attributes_apart(tmp_path):
    """A resumed campaign differs from an uninterrupted one by its root attribute
    ``resumed`` (and the tool version of a later run): listed, exit 0; a real attribute
    change (the file type) still exits 4."""
    import shutil

    import h5py

    a = _modes_file(tmp_path, "a")
    (tmp_path / "b").mkdir()
    b = tmp_path / "b" / "modes.h5"
    shutil.copy(a, b)
    with h5py.File(b, "a") as f:
        f.attrs["resumed"] = 1
        f.attrs["tool_version"] = "9.9.9"
    r = lvdyn("compare", str(tmp_path / "a"), str(tmp_path / "b"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "provenance only (not a change): modes.h5 /@resumed" in r.stdout
    assert "/@tool_version" in r.stdout
    with h5py.File(b, "a") as f:
        # not provenance: a change (format_version is provenance too: files of two format
        # versions compare, test_registry)
        f.attrs["filetype"] = "lvdyn/hopf-locus"
    r = lvdyn("compare", str(tmp_path / "a"), str(tmp_path / "b"))
    assert r.returncode == 4, r.stdout + r.stderr


def test_the_stage_of_a_killed_run_is_removed_by_the_next_run(tmp_path):
    """SIGKILL leaves the private stage (nothing can clean up after it); the next run into
    the directory removes it once its process is gone and it is older than STALE_AGE_S.
    A young one, and one of a live process, are left alone."""
    import signal as sig
    import time as _time

    from launcher_cli.io.staging import STALE_AGE_S

    out = tmp_path / "out"
    out.mkdir()
    patch = ("import time, launcher_cli.analyses.modes as M\n"
             "def run(*a, **k):\n    time.sleep(600)\nM.run = run")
    prog = [sys.executable, "-c", patch + "\nfrom launcher_cli.cli import main\n"
            "import sys\nsys.argv[0] = 'lvdyn'\nmain()", "modes", AVUM, "--out", str(out),
            *FAST_MODES]
    p = subprocess.Popen(prog, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(600):
            if any(n.startswith(".modes.") for n in listing(out)):
                break
            _time.sleep(0.1)
    finally:
        p.send_signal(sig.SIGKILL)
        p.wait()
    stale = [out / n for n in listing(out) if n.startswith(".modes.")]
    assert len(stale) == 1, listing(out)
    young = out / f".modes.{p.pid}-0000beef.tmp"          # dead, but just made
    young.mkdir()
    live = out / f".modes.{os.getpid()}-0000cafe.tmp"     # this process: alive
    live.mkdir()
    old = _time.time() - 2 * STALE_AGE_S
    for d in (stale[0], live):
        os.utime(d, (old, old))
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, "--no-plots", "-q")
    assert r.returncode == 0, r.stderr
    assert listing(out) == sorted(["modes.h5", young.name, live.name])


# --- class 8: report reads through the same validation as show -------------------------------

def test_report_names_untrusted_files_as_failures(tmp_path, trajectory_file):
    import json
    import shutil

    import h5py

    res = tmp_path / "res"
    good = _modes_file(res, "good")
    for name, edit in (("future", lambda f: f.attrs.__setitem__("format_version", "99.0")),
                       ("noprov", lambda f: f.__delitem__("/provenance/config_yaml"))):
        (res / name).mkdir()
        shutil.copy(good, res / name / "modes.h5")
        with h5py.File(res / name / "modes.h5", "a") as f:
            edit(f)
    (res / "traj").mkdir()
    _truncated(trajectory_file, res / "traj" / "trajectory.h5")
    summary = tmp_path / "s.json"
    r = lvdyn("report", str(res), "--summary", str(summary))
    assert r.returncode == 0, r.stderr
    s = json.loads(summary.read_text())
    failures = s["failures"]
    assert len(failures) == 3, failures
    assert any(f.startswith("future/modes.h5") and "format version 99.0" in f
               for f in failures)
    assert any(f.startswith("noprov/modes.h5") and "/provenance/config_yaml" in f
               for f in failures)
    assert any(f.startswith("traj/trajectory.h5") and "truncated or corrupted" in f
               for f in failures)
    assert s["all_passed"] is False
    assert "trajectory" not in s["not_run"], "a damaged file is not 'not run'"
    assert s["skipped"] == []
    assert not any(v["config"] in ("future", "noprov") for v in s["verdicts"])
    assert r.stderr.count("not trusted") == 3
    page = (res / "report" / "index.html").read_text()
    assert page.count("not trusted") >= 3


# --- class 10: smaller items -----------------------------------------------------------------

def test_a_rerun_removes_its_own_stale_plots_only(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    mine = [out / "modes_t72.png", out / "modes_shapes.pdf"]       # an earlier run's
    others = [out / "margins_versus_time.png", out / "modes_campaign_mass.png",
              out / "modes_notes.txt"]
    for p in mine + others:
        p.write_bytes(b"old")
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, "--no-plots", "-q")
    assert r.returncode == 0, r.stderr
    assert listing(out) == sorted(["modes.h5"] + [p.name for p in others])


def test_sigterm_while_planning_a_campaign_says_terminated(tmp_path):
    out = tmp_path / "o"
    patch = ("import os, signal, time, launcher_cli.analyses.campaign_cases as C\n"
             "def plan(*a, **k):\n    os.kill(os.getpid(), signal.SIGTERM)\n"
             "    time.sleep(60)\nC.trajectory_plan = plan")
    r = lvdyn("trajectory", LAUNCHER, "--monte-carlo", "2", "--workers", "1",
              "--out", str(out), code=patch)
    assert r.returncode == 143, r.stderr
    one_line(r, "terminated: no output written")
    assert listing(out) == []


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


def test_campaign_refuses_a_special_file_at_its_results_path(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "trajectory_campaign.h5")
    r = lvdyn("trajectory", LAUNCHER, "--monte-carlo", "2", "--workers", "1",
              "--out", str(out))
    assert r.returncode == 2, r.stderr
    one_line(r, str(out / "trajectory_campaign.h5"), "FIFO")
    assert listing(out) == ["trajectory_campaign.h5"]
    assert stat.S_ISFIFO(os.lstat(out / "trajectory_campaign.h5").st_mode)
