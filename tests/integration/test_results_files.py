"""Results files read back: the results contract, and damaged or foreign files named.

Every CLI case runs the CLI in a fresh interpreter (``python -c ... main()``, the
``lvdyn`` helper of tests/conftest.py).  The reference is the results contract of
docs/errors.md and the declared layouts (groups, ``units``, provenance attributes); exact
(names, attributes and exit codes), no numeric tolerance.

- modes, hopf and sdre-fos-sim files open as labelled arrays (xarray/h5netcdf), each
  dataset with its ``units``; ``show`` reads the old layout, and names a file without
  provenance, a missing file and a non-HDF5 file.
- a truncated HDF5 file, one tagged lvdyn/trajectory without its group, a stored config
  that is not YAML and a non-increasing time are exit 2 naming the file, from a real
  trajectory file of the shipped launcher damaged in the test; ``show`` names a truncated
  file as truncated.
- provenance: two copies of one results file differing by ``resumed`` and ``tool_version``
  compare equal (exit 0, listed), a real attribute change exits 4.
- a file whose inside is damaged (a bad symbol table: HDF5's RuntimeError on visiting it) is
  exit 2 naming it in show and compare; show refuses a stored config that is not YAML.
- report: a format-99 copy, a copy without provenance and a truncated trajectory file are
  three named failures in the summary JSON and on the page, with no verdicts.
- report reads through the checks of show and of --trajectory (issue 25, class 8, second
  round): a foreign file, a file damaged inside, one without its /trajectory group, a
  stored config that is not YAML, a repeated time, a NaN in a history (the angle of attack)
  and a modes file named trajectory.h5, each a trajectory.h5 of its own folder, are each
  one named "not trusted" failure (summary, stderr), all_passed false, no verdict from
  them; exact (names and counts).
- the flight-conditions sources (model.conditions): the trajectory file's conditions equal
  the ascent flown now with the same settings, within the error of linear interpolation
  between the file's 2 s samples, h^2/8 max|f''| with f'' taken from the flown ascent at
  0.25 s (a second method: the bound is computed, not assumed); max qbar at the same time
  within one output interval.
- margins --trajectory on a file damaged inside (the readability check in open_results) is
  exit 2 naming the file; show on a file tagged lvdyn/trajectory without its group is exit
  2 naming the group; compare with one side without provenance, with a stored config that
  is not YAML, or without its analysis group is exit 2 naming that file, not 4; exact.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from launcher_cli.io.h5 import FORMAT_VERSION

from ..conftest import AVUM, FAST_MODES, LAUNCHER, listing, lvdyn, one_line
from .test_cli_errors import EXPR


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


@pytest.fixture(scope="module")
def trajectory_file(tmp_path_factory):
    """A real trajectory results file of the shipped launcher (coarse output and
    tolerance: the tests damage it, its numbers are not checked)."""
    out = tmp_path_factory.mktemp("traj")
    r = lvdyn("trajectory", LAUNCHER, "--out", str(out), "--no-plots", "-q",
              "--set", "analyses.trajectory.output_interval_s=2.0",
              "--set", "analyses.trajectory.rtol=1e-6",
              "--set", "mission.guidance.upper_pitch_rate_deg_s=-0.1909")
    assert r.returncode == 0, r.stderr
    return out / "trajectory.h5"


def test_the_trajectory_file_source_is_the_ascent_flown_now(trajectory_file):
    from launcher_cli.config import load_config
    from launcher_cli.model.conditions import conditions_source

    loaded = load_config(LAUNCHER, ["analyses.trajectory.output_interval_s=2.0",
                                    "analyses.trajectory.rtol=1e-6",
                                    "mission.guidance.upper_pitch_rate_deg_s=-0.1909"])
    flown = conditions_source(loaded)
    from_file = conditions_source(loaded, trajectory_file)
    fine = np.arange(20.0, 100.0 + 1e-9, 0.25)
    dense = flown.at(fine, "t")
    times = [25.3, 51.0, 77.7, 99.1]
    a, b = flown.at(times, "t"), from_file.at(times, "t")
    h = 2.0                                      # the file's output interval [s]
    # the sampled second difference slightly underestimates max|f''| between samples: x 1.5
    for name in ("velocity", "dynamic_pressure", "mach"):
        f = np.array([getattr(c, name) for c in dense])
        bound = h**2 / 8 * np.max(np.abs(np.diff(f, 2))) / 0.25**2
        for x, y in zip(a, b, strict=True):
            assert abs(getattr(x, name) - getattr(y, name)) <= 1.5 * bound + \
                1e-6 * abs(getattr(x, name)), (name, x.time)
    assert abs(flown.max_qbar().time - from_file.max_qbar().time) <= h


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


def _corrupted_inside(src: Path, dst: Path) -> None:
    """The file's bytes past its superblock overwritten: it opens, its objects do not."""
    raw = bytearray(src.read_bytes())
    raw[4096:4096 + 8192] = b"\xff" * len(raw[4096:4096 + 8192])
    dst.write_bytes(bytes(raw))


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


# --- class 7: campaign and run faults ---------------------------------------------------------

def _modes_file(tmp_path: Path, name: str) -> Path:
    out = tmp_path / name
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, "--no-plots", "-q")
    assert r.returncode == 0, r.stderr
    return out / "modes.h5"


def test_compare_lists_provenance_only_attributes_apart(tmp_path):
    """A resumed campaign differs from an uninterrupted one by its root attribute
    ``resumed`` (and the tool version of a later run): listed, exit 0; a real attribute
    change (a dataset's units) still exits 4."""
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
        # versions compare, test_registry; another file type without its group is bad input)
        f["/modes/frequency"].attrs["units"] = "rad/s"
    r = lvdyn("compare", str(tmp_path / "a"), str(tmp_path / "b"))
    assert r.returncode == 4, r.stdout + r.stderr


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


def test_a_file_damaged_inside_is_bad_input_in_show_and_compare(tmp_path):
    a = _modes_file(tmp_path, "a")
    (tmp_path / "b").mkdir()
    bad = tmp_path / "b" / "modes.h5"
    _corrupted_inside(a, bad)
    for r in (lvdyn("show", str(bad)), lvdyn("compare", str(a.parent), str(bad.parent))):
        assert r.returncode == 2, r.stderr
        one_line(r, str(bad), "truncated or corrupted")
    _bad_stored_config(a, bad)
    r = lvdyn("show", str(bad))
    assert r.returncode == 2, r.stderr
    one_line(r, str(bad), "stored config", "not valid YAML")


def _foreign(src: Path, dst: Path) -> None:
    with h5py.File(dst, "w") as f:
        f["x"] = [1.0, 2.0]


def _without_provenance(src: Path, dst: Path) -> None:
    import shutil

    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        del f["/provenance"]


def _nan_history(src: Path, dst: Path) -> None:
    import shutil

    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        f["/trajectory/alpha"][1] = np.nan          # not a history --trajectory uses


def _modes_named_trajectory(src: Path, dst: Path) -> None:
    from launcher_cli.analyses.common import AnalysisResult
    from launcher_cli.io.h5 import write_results

    res = AnalysisResult("modes")
    res.add("/modes/frequency", np.array([[1.0, 2.0]]), "Hz", "natural frequency")
    written = write_results(res, dst.parent / "m", "a: 1\n", "lvdyn modes x.yaml")
    written.rename(dst)
    written.parent.rmdir()


DAMAGES = {"foreign": (_foreign, "not an lvdyn results file"),
           "inside": (_corrupted_inside, "truncated or corrupted"),
           "nogroup": (_without_group, "/trajectory"),
           "badyaml": (_bad_stored_config, "not valid YAML"),
           "timeflat": (_time_not_increasing, "/trajectory/time is not increasing"),
           "nan": (_nan_history, "/trajectory/alpha holds a value that is not finite"),
           "wrongtype": (_modes_named_trajectory, "tagged 'lvdyn/modes'")}


def test_report_trusts_a_trajectory_file_only_as_show_and_trajectory_do(tmp_path,
                                                                        trajectory_file):
    import json

    res = tmp_path / "res"
    for name, (make, _) in DAMAGES.items():
        (res / name).mkdir(parents=True)
        make(trajectory_file, res / name / "trajectory.h5")
    summary = tmp_path / "s.json"
    r = lvdyn("report", str(res), "--summary", str(summary))
    assert r.returncode == 0, r.stderr
    s = json.loads(summary.read_text())
    assert len(s["failures"]) == len(DAMAGES), s["failures"]
    for name, (_, needle) in DAMAGES.items():
        line = [f for f in s["failures"] if f.startswith(f"{name}/trajectory.h5: ")]
        assert len(line) == 1 and "not trusted: " in line[0] and needle in line[0], \
            (name, s["failures"])
    assert s["all_passed"] is False and s["skipped"] == []
    assert not any(v["config"] in DAMAGES for v in s["verdicts"])
    assert r.stderr.count("not trusted") == len(DAMAGES), r.stderr


def test_show_and_compare_refuse_an_incomplete_file(tmp_path, trajectory_file):
    from typer.testing import CliRunner

    from launcher_cli.cli import app

    def run(*args):                     # in this process: a refusal before any work
        r = CliRunner().invoke(app, list(args))
        return r.exit_code, " ".join(r.output.split())

    bad = tmp_path / "nogroup" / "trajectory.h5"
    bad.parent.mkdir()
    _corrupted_inside(trajectory_file, bad)          # open_results reads every object
    code, text = run("margins", LAUNCHER, "--trajectory", str(bad), "--out",
                     str(tmp_path / "o"), "--no-plots", "--set",
                     "analyses.margins.times_s=[50.0]")
    assert code == 2 and str(bad) in text and "truncated or corrupted" in text, text
    assert listing(tmp_path / "o") == []
    _without_group(trajectory_file, bad)
    code, text = run("show", str(bad))
    assert code == 2 and str(bad) in text and "no /trajectory group" in text, text
    for make, needle in ((_without_provenance, "no /provenance/config_yaml"),
                         (_bad_stored_config, "not valid YAML"),
                         (_without_group, "no /trajectory group")):
        make(trajectory_file, bad)
        code, text = run("compare", str(trajectory_file.parent), str(bad.parent))
        assert code == 2 and str(bad) in text and needle in text, text
