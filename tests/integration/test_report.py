"""lvdyn report and lvdyn compare: the page from the shipped configs' results (reduced fast
settings), synthetic margins and filter-opt files in their documented layout, verdicts,
embedded images, HTML structure, missing analyses; compare on a run against itself and
against a perturbed copy.

``compare`` exit 0 on a run against itself holds on any machine: the same files on both
sides.  The perturbed copy's reported change (1e-4) is checked to 1e-6 relative (x (1 +
1e-4) and back: rounding only).  Synthetic verdict values are exact.
"""

from __future__ import annotations

import base64
import io
import json
import re
import shutil
import sys
from html.parser import HTMLParser
from pathlib import Path

import h5py
import matplotlib.image as mpimg
import numpy as np
import pytest
from typer.testing import CliRunner

from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.cli import app
from launcher_cli.io.h5 import write_results
from launcher_cli.io.report import build_report, command_config

from ..conftest import CONFIGS

runner = CliRunner()

# the shipped configs, reduced: (subcommand, config, overrides)
FAST_RUNS = [
    ("modes", "launcher.yaml", ["analyses.modes.times_s=[0.0, 72.0, 200.0]",
                                "analyses.modes.element_length_m=0.5"]),
    ("modes", "avum.yaml", ["analyses.modes.element_length_m=0.2"]),
    ("trajectory", "launcher.yaml", ["mission.guidance.upper_pitch_rate_deg_s=-0.1909",
                                     "analyses.trajectory.rtol=1e-6",
                                     "analyses.trajectory.output_interval_s=5.0",
                                     "analyses.trajectory.flight_condition_interval_s=20.0"]),
    ("hopf-locus", "avum.yaml", ["analyses.hopf.grid=11", "analyses.hopf.seed_grid=11",
                                 "analyses.hopf.tolerance=1e-7",
                                 "analyses.hopf.simulation_points=300"]),
    ("sdre-fos-sim", "sdre_benchmark.yaml", ["analyses.sdre_fos.duration_s=3.0"]),
]
SECTION_IDS = ["summary", "modes", "trajectory", "margins", "filter-opt", "hopf-locus",
               "sdre-fos-sim"]


# ----------------------------------------------------------------------------- fixtures
def _margins_group(res: AnalysisResult, g: str, shift: float = 0.0) -> None:
    """A margins-layout group: 4 slices x 3 cases; the phase margin of case 'aero_low'
    at slice 2 (t = 72 s) is 25 deg continuous, 24.5 deg sampled (the verdict), against a
    30 deg requirement (the only violation)."""
    t = np.array([10.0, 40.0, 72.0, 110.0])
    cases = ["nominal", "aero_low", "aero_high"]
    nt, nc = len(t), len(cases)
    base = np.ones((nt, nc))
    m = {"aero_gain_margin": 8.0 * base, "rigid_gain_margin": 10.0 * base + shift,
         "phase_margin": 40.0 * base + shift, "delay_margin": 0.05 * base,
         "disk_margin": 0.5 * base, "stable": np.ones((nt, nc), bool)}
    m["aero_gain_margin"][0, 2] = np.nan            # does not exist there
    m["phase_margin"][2, 1] = 25.0 + shift
    m["rigid_gain_margin"][3, 0] = 7.0 + shift      # met, closest to its 6 dB
    units = {"aero_gain_margin": "dB", "rigid_gain_margin": "dB", "phase_margin": "deg",
             "delay_margin": "s", "disk_margin": "1", "stable": "1"}
    res.add(f"{g}/time", t, "s", "flight time")
    res.add(f"{g}/case_names", cases, "1", "cases")
    for k, v in m.items():
        res.add(f"{g}/{k}", v, units[k], k)
    peak = np.full((nt, nc, 2), -12.0)
    peak[1, 2, 1] = -3.0
    res.add(f"{g}/mode_peak_gain", peak, "dB", "peak gain per mode")
    res.add(f"{g}/mode_names", ["mode 1", "mode 2"], "1", "modes")
    names = ["rigid_gain_margin", "phase_margin", "mode_peak_gain"]
    limits = np.array([6.0, 30.0, -6.0])
    res.add(f"{g}/requirements/name", names, "1", "requirement")
    res.add(f"{g}/requirements/limit", limits, "1", "limit")
    res.add(f"{g}/requirements/units", ["dB", "deg", "dB"], "1", "units")
    # the verdict is the sampled loop's (0.5 below the continuous margins here), the
    # continuous loop's pass flags beside it
    d = {k: m[k] - 0.5 for k in ("phase_margin", "rigid_gain_margin")}
    for k in d:
        res.add(f"{g}/discrete/{k}", d[k], units[k], f"discrete {k}")
    ps = np.stack([d["rigid_gain_margin"] >= 6.0, d["phase_margin"] >= 30.0,
                   peak.max(axis=2) <= -6.0], axis=2)
    res.add(f"{g}/pass", ps, "1", "requirement met (sampled loop)")
    res.add(f"{g}/pass_continuous", np.stack([m["rigid_gain_margin"] >= 6.0,
                                              m["phase_margin"] >= 30.0,
                                              peak.max(axis=2) <= -6.0], axis=2), "1",
            "requirement met (continuous loop)")
    res.attributes[g] = {"verdict_loop": "sampled"}
    w = np.logspace(-1, 2, 200)
    for k in range(nt):
        res.add(f"{g}/slices/{k}/A", -np.eye(2), "1", "A")
        res.add(f"{g}/slices/{k}/state_names", ["theta", "q"], "1", "states")
        res.add(f"{g}/frequency_response/{k}/omega", w, "rad s-1", "frequency")
        res.add(f"{g}/frequency_response/{k}/gain_db", 20 - 20 * np.log10(w) * 1.5, "dB",
                "gain")
        res.add(f"{g}/frequency_response/{k}/phase_deg", -90 - 60 * np.tanh(np.log10(w)),
                "deg", "phase")


def write_margins(out: Path) -> Path:
    res = AnalysisResult("margins")
    _margins_group(res, "/margins")
    return write_results(res, out, "vehicle: synthetic\n",
                         "lvdyn margins configs/launcher.yaml --out x")


def write_filter_opt(out: Path) -> Path:
    res = AnalysisResult("filter-opt")
    res.add("/filter-opt/x", np.array([0.3, 12.0, 0.7]), "1", "parameters")
    for n, wn in (("attitude", 30.0), ("rate", 45.0)):
        z = wn * np.array([-0.05 + 1j, -0.05 - 1j])
        p = wn * np.array([-0.7 + 0.7j, -0.7 - 0.7j])
        res.add(f"/filter-opt/{n}/zeros", z, "rad s-1", "zeros")
        res.add(f"/filter-opt/{n}/poles", p, "rad s-1", "poles")
    res.add("/filter-opt/history/objective", np.array([3.0, 2.0, 1.5, 1.4]), "1", "objective")
    _margins_group(res, "/filter-opt/margins_before")
    _margins_group(res, "/filter-opt/margins_after", shift=10.0)   # all met after
    res.add("/filter-opt/pareto/attenuation", np.array([-20.0, -15.0, -10.0]), "dB", "att")
    res.add("/filter-opt/pareto/phase_margin", np.array([30.0, 38.0, 45.0]), "deg", "pm")
    return write_results(res, out, "vehicle: synthetic\n",
                         "lvdyn filter-opt configs/launcher.yaml")


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> Path:
    """The shipped configs' results at reduced settings, plus synthetic margins and
    filter-opt files: one results tree for the whole module."""
    root = tmp_path_factory.mktemp("results")
    for sub, cfg, sets in FAST_RUNS:
        args = [sub, str(CONFIGS / cfg), "--out", str(root / Path(cfg).stem), "--no-plots",
                "--quiet"]
        for s in sets:
            args += ["--set", s]
        with pytest.MonkeyPatch.context() as mp:      # the command line the file records
            mp.setattr(sys, "argv", ["lvdyn", *args])
            r = runner.invoke(app, args)
        assert r.exit_code == 0, (sub, cfg, r.output)
    write_margins(root / "launcher")
    write_filter_opt(root / "launcher")
    return root


# ----------------------------------------------------------------------------- helpers
VOID = {"meta", "img", "br", "hr", "input", "link", "col", "area", "base", "source", "wbr"}


class Balance(HTMLParser):
    """Checks every non-void tag is closed in order."""

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.ids: list[str] = []
        self.imgs: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.append(a["id"])
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.stack.pop()

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
        else:
            self.stack.pop()


def parse(html: str) -> Balance:
    p = Balance()
    p.feed(html)
    p.close()
    return p


def summary_rows(html: str) -> list[list[str]]:
    body = html.split('<table class="summary">', 1)[1].split("</table>", 1)[0]
    return [re.findall(r"<td[^>]*>(.*?)</td>", row)
            for row in re.findall(r"<tr class=[^>]*>(.*?)</tr>", body)]


# ----------------------------------------------------------------------------- report
def test_report_from_shipped_results(shipped, tmp_path):
    out = tmp_path / "page.html"
    js = tmp_path / "summary.json"
    r = runner.invoke(app, ["report", str(shipped), "--out", str(out), "--summary", str(js)])
    assert r.exit_code == 0, r.output
    html = out.read_text()
    p = parse(html)
    assert not p.errors and not p.stack, (p.errors, p.stack)
    for sid in SECTION_IDS:
        assert sid in p.ids, sid
    for sub in ("modes-launcher", "modes-avum", "trajectory-launcher", "hopf-locus-avum",
                "sdre-fos-sim-sdre_benchmark", "margins-launcher", "filter-opt-launcher"):
        assert sub in p.ids, sub
    assert "Not run" not in html               # every analysis has a section
    assert "could not be read" not in html and "not trusted" not in html
    # self-contained: every image embedded, and each one a PNG matplotlib can read
    assert len(p.imgs) >= 12
    for src in p.imgs:
        assert src.startswith("data:image/png;base64,")
        data = base64.b64decode(src.split(",", 1)[1], validate=True)
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(io.BytesIO(data), format="png")
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert "http://" not in html.replace("http://www.w3.org", "")
    # provenance of each section: config file, tool version, command, creation time
    assert html.count("<td>config file</td>") == 7
    assert "<code>" + str(CONFIGS / "avum.yaml") + "</code>" in html
    for k in ("tool version", "command", "created"):
        assert html.count(f"<td>{k}</td>") == 7
    # the tables a reviewer reads
    assert "Drain-out path crossings of the locus" in html and "becomes unstable" in html
    assert "Orbit reached against the target" in html and "stage1 burn-out" in html
    assert "Bending frequencies per flight-time slice" in html
    assert "Per-case metrics" in html and "aero_50" in html
    assert "before and after optimisation" in html and "Pareto front" in html
    assert "Nichols chart at the worst slice (t = 72 s)" in html
    assert "Bode at the worst slice (t = 72 s)" in html
    assert "Sampled loop (the verdict)" in html and "reported beside the verdict" in html

    summ = json.loads(js.read_text(), parse_constant=lambda c: pytest.fail(c))
    got = {(v["analysis"], v["config"], v["requirement"]): v for v in summ["verdicts"]}
    # the shipped drain plan crosses the locus twice: the path is not stable
    hopf = got[("hopf-locus", "avum", "drain-out path stable")]
    assert hopf["passed"] is False and hopf["value"] > 0
    assert got[("trajectory", "launcher", "orbit reached against target")]["passed"] is True
    # half the aerodynamics keeps a steady-state error above the 5 mrad band (README)
    sd = got[("sdre-fos-sim", "sdre_benchmark", "SDRE-FOS tracking, every case")]
    assert sd["passed"] is False and sd["where"] == "case 'aero_50'"
    assert summ["all_passed"] is False and summ["not_run"] == []
    assert summ["results"]["launcher/modes.h5"]["config_file"].endswith("launcher.yaml")
    tr = summ["results"]["launcher/trajectory.h5"]["key_numbers"]
    assert 2e4 < tr["max_dynamic_pressure_Pa"] < 1e5
    # the summary table at the top holds the same verdicts, coloured
    rows = summary_rows(html)
    assert len(rows) == len(summ["verdicts"])
    assert sum(r[4] == "FAIL" for r in rows) == summ["n_failed"]
    assert 'class="fail">FAIL' in html and 'class="pass">PASS' in html


def test_margins_verdicts_name_the_worst_case(shipped):
    _, summ = build_report(shipped)
    got = {(v["analysis"], v["requirement"]): v for v in summ["verdicts"]}
    pm = got[("margins", "phase_margin")]
    assert pm["passed"] is False
    assert pm["value"] == pytest.approx(25.0 - 0.5)           # the sampled loop's
    assert pm["where"] == "t = 72 s, case 'aero_low'"
    assert "5.5 deg short of the limit" in pm["worst"]
    gm = got[("margins", "rigid_gain_margin")]
    assert gm["passed"] is True and gm["value"] == pytest.approx(7.0 - 0.5)
    assert gm["where"] == "t = 110 s, case 'nominal'" and ">= 6 dB" in gm["criterion"]
    # an upper bound, read from the pass flags: the worst mode peak is the largest
    mp = got[("margins", "mode_peak_gain")]
    assert mp["passed"] is False and mp["value"] == pytest.approx(-3.0)
    assert "<= -6 dB" in mp["criterion"]
    assert mp["where"] == "t = 40 s, case 'aero_high', mode 'mode 2'"
    # after the optimisation every requirement but the mode peak is met
    after = {k[1]: v for k, v in got.items() if k[0] == "filter-opt"}
    assert after["after optimisation: phase_margin"]["passed"] is True
    assert after["after optimisation: phase_margin"]["value"] == pytest.approx(34.5)


def test_missing_analysis_is_one_line_and_still_builds(shipped, tmp_path):
    root = tmp_path / "partial"
    shutil.copytree(shipped, root)
    (root / "launcher" / "trajectory.h5").unlink()
    (root / "launcher" / "margins.h5").unlink()
    (root / "launcher" / "filter-opt.h5").unlink()
    (root / "junk").mkdir()
    (root / "junk" / "notours.h5").write_bytes(b"not hdf5 at all")
    with h5py.File(root / "junk" / "foreign.h5", "w") as f:
        f["x"] = 1.0
    r = runner.invoke(app, ["report", str(root)])
    assert r.exit_code == 0, r.output
    html = (root / "report" / "index.html").read_text()
    p = parse(html)
    assert not p.errors and not p.stack
    assert html.count("Not run: no trajectory.h5 results file") == 1
    assert "Not run: no margins.h5 results file" in html
    assert "Not run: no filter-opt.h5 results file" in html
    assert "junk/notours.h5: not a readable HDF5 file" in html
    assert "junk/foreign.h5: not an lvdyn results file" in html
    for sid in SECTION_IDS:
        assert sid in p.ids
    assert "not run: trajectory, margins, filter-opt" in r.output


def test_a_malformed_file_is_a_named_failure(tmp_path):
    """Issue 25 class 8: a trajectory file without its histories is refused as
    ``--trajectory`` refuses it; a modes file show reads but whose results are not in the
    documented layout gives no verdict either: both "not trusted", failures, all_passed
    false."""
    res = AnalysisResult("trajectory")
    res.add("/trajectory/time", np.arange(3.0), "s", "t")       # nothing else
    write_results(res, tmp_path / "broken", "x: 1\n", "lvdyn trajectory broken.yaml")
    res = AnalysisResult("modes")
    res.add("/modes/time", np.arange(3.0), "s", "t")            # no frequency
    write_results(res, tmp_path / "partial", "x: 1\n", "lvdyn modes partial.yaml")
    html, summ = build_report(tmp_path)
    assert summ["results"]["broken/trajectory.h5"]["error"] == (
        "not trusted: tagged 'lvdyn/trajectory' but it has no /trajectory/relative_speed: "
        "not a complete trajectory results file (written by another program, or "
        "truncated); re-run 'lvdyn trajectory'")
    assert summ["results"]["partial/modes.h5"]["error"].startswith(
        "not trusted: its results cannot be read (KeyError")
    assert len(summ["failures"]) == 2 and summ["all_passed"] is False
    assert html.count("not trusted") >= 2
    assert not parse(html).errors


def test_report_bad_input_exit_2(tmp_path):
    r = runner.invoke(app, ["report", str(tmp_path / "nope")])
    assert r.exit_code == 2 and "no such results directory" in r.output
    r = runner.invoke(app, ["report", str(tmp_path)])           # empty: builds, all not run
    assert r.exit_code == 0
    assert "No requirement verdicts" in (tmp_path / "report" / "index.html").read_text()


@pytest.mark.parametrize("cmd, cfg", [
    ("lvdyn modes configs/launcher.yaml --out x --set a.b=1", "configs/launcher.yaml"),
    ("lvdyn hopf --set 'a=[1, 2]' --quiet cfg.yaml", "cfg.yaml"),
    ("lvdyn trajectory --plot-format svg --no-plots 'my dir/c.yaml'", "my dir/c.yaml"),
    ("lvdyn modes", ""),
])
def test_command_config(cmd, cfg):
    assert command_config(cmd) == cfg


# ----------------------------------------------------------------------------- compare
def test_compare_a_run_with_itself_exit_0(shipped):
    r = runner.invoke(app, ["compare", str(shipped), str(shipped)])
    assert r.exit_code == 0, r.output
    assert "no change beyond tolerance" in r.output
    r = runner.invoke(app, ["compare", str(shipped), str(shipped), "--json"])
    d = json.loads(r.output)
    assert d["changed"] is False and d["changes"] == [] and len(d["files"]) == 7
    assert d["n_datasets_compared"] > 100


def _copy(shipped: Path, dst: Path) -> Path:
    shutil.copytree(shipped, dst, ignore=shutil.ignore_patterns("report"))
    return dst


def test_compare_names_the_perturbed_dataset_exit_4(shipped, tmp_path):
    b = _copy(shipped, tmp_path / "b")
    with h5py.File(b / "launcher" / "modes.h5", "r+") as f:
        f["/modes/frequency"][1, 2] *= 1.0 + 1e-4
        f.attrs["created"] = "2000-01-01T00:00:00+00:00"     # provenance: ignored
        f.attrs["command"] = "lvdyn modes elsewhere.yaml"
    r = runner.invoke(app, ["compare", str(shipped), str(b), "--json"])
    assert r.exit_code == 4, r.output
    d = json.loads(r.output)
    assert [(c["file"], c["name"]) for c in d["changes"]] == [
        ("launcher/modes.h5", "/modes/frequency")]
    c = d["changes"][0]
    assert c["index"] == [1, 2] and c["n_changed"] == 1
    assert c["max_rel_change"] == pytest.approx(1e-4, rel=1e-6)
    r = runner.invoke(app, ["compare", str(shipped), str(b)])
    assert r.exit_code == 4 and "/modes/frequency" in r.output and "[1, 2]" in r.output
    # within tolerance: nothing changed
    r = runner.invoke(app, ["compare", str(shipped), str(b), "--rtol", "1e-3"])
    assert r.exit_code == 0, r.output


def test_compare_strings_shapes_attributes_nan(tmp_path):
    def write(out: Path, names: list[str], n: int, note: str, nan_at: int | None) -> Path:
        res = AnalysisResult("modes")
        v = np.linspace(1.0, 2.0, n)
        if nan_at is not None:
            v[nan_at] = np.nan
        res.add("/modes/time", v, "s", "t")
        res.add("/modes/names", names, "1", "names")
        res.add("/modes/flag", np.array([True, False]), "1", "flags")
        res.attributes["/modes"] = {"note": note}
        return write_results(res, out, "a: 1\n", "lvdyn modes c.yaml")

    write(tmp_path / "a" / "x", ["p", "q"], 4, "n", 2)
    write(tmp_path / "b" / "x", ["p", "q"], 4, "n", 2)           # NaN == NaN
    r = runner.invoke(app, ["compare", str(tmp_path / "a"), str(tmp_path / "b")])
    assert r.exit_code == 0, r.output
    write(tmp_path / "b" / "x", ["p", "r"], 5, "m", None)
    r = runner.invoke(app, ["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--json"])
    assert r.exit_code == 4
    ch = {c["name"]: c for c in json.loads(r.output)["changes"]}
    assert ch["/modes/time"]["kind"] == "shape" and "(4,) -> (5,)" in ch["/modes/time"][
        "detail"]
    assert ch["/modes/names"]["index"] == [1] and "'q' -> 'r'" in ch["/modes/names"]["detail"]
    assert "/modes@note" in ch
    # a NaN appearing is a change; files given directly work too
    write(tmp_path / "c" / "x", ["p", "q"], 4, "n", None)
    r = runner.invoke(app, ["compare", str(tmp_path / "a" / "x" / "modes.h5"),
                            str(tmp_path / "c" / "x" / "modes.h5"), "--json"])
    assert r.exit_code == 4
    (c,) = json.loads(r.output)["changes"]
    assert c["name"] == "/modes/time" and c["index"] == [2]


def test_compare_bad_input_exit_2(shipped, tmp_path):
    r = runner.invoke(app, ["compare", str(shipped), str(tmp_path / "missing")])
    assert r.exit_code == 2 and "no such results directory" in r.output
    (tmp_path / "empty").mkdir()
    r = runner.invoke(app, ["compare", str(shipped), str(tmp_path / "empty")])
    assert r.exit_code == 2 and "no results file" in r.output
    other = tmp_path / "other" / "launcher"
    other.mkdir(parents=True)
    with h5py.File(other / "modes.h5", "w") as f:
        f["x"] = 1.0
    r = runner.invoke(app, ["compare", str(shipped), str(tmp_path / "other")])
    assert r.exit_code == 2 and "not an lvdyn results file" in r.output
    r = runner.invoke(app, ["compare", str(shipped), str(shipped), "--rtol", "-1"])
    assert r.exit_code == 2


def test_sdre_results_of_format_1_are_still_read(shipped, tmp_path):
    """Files written before the results contract of format 2 (``/sim/<case>/...`` with
    stacked arrays) still report: the format-2 file's numbers rewritten in the old layout."""
    root = tmp_path / "old"
    (root / "sdre_benchmark").mkdir(parents=True)
    src = shipped / "sdre_benchmark" / "sdre-fos-sim.h5"
    dst = root / "sdre_benchmark" / "sdre-fos-sim.h5"
    with h5py.File(src) as f, h5py.File(dst, "w") as g:
        for k, v in f.attrs.items():
            g.attrs[k] = v
        g.attrs["format_version"] = "1.0"
        f.copy("/provenance", g)
        new = f["/sdre-fos-sim"]
        cases = [c.decode() for c in new["case"][()]]
        states = [c.decode() for c in new["state_names"][()]]
        inputs = [c.decode() for c in new["input_names"][()]]
        s = h5py.string_dtype()
        g.create_dataset("/sim/case_names", data=np.array(cases, dtype=object), dtype=s)
        g.create_dataset("/sim/state_names", data=np.array(states, dtype=object), dtype=s)
        g.create_dataset("/sim/input_names", data=np.array(inputs, dtype=object), dtype=s)
        for i, c in enumerate(cases):
            o, n = g.create_group(f"/sim/{c}"), new[f"cases/{c}"]
            o.attrs["aero_scale"] = new["aero_scale"][i]
            o.attrs["noise"] = n.attrs["noise"]
            for k in new["metrics"]:
                o[f"metrics/{k}"] = new["metrics"][k][i]
            o["time"], o["fine_time"] = n["time"][()], n["fine_time"][()]
            for name, names in (("state", states), ("state_estimate", states),
                                ("reference", states), ("fine_state", states),
                                ("deflection", inputs)):
                o[name] = np.column_stack([n[f"{name}/{x}"][()] for x in names])
    html, summ = build_report(root)
    (v,) = summ["verdicts"]
    assert v["analysis"] == "sdre-fos-sim" and v["where"] == "case 'aero_50'"
    assert "not trusted" not in html and "Per-case metrics" in html


def test_the_flexible_trajectory_section_shows_loads_and_the_predicted_loop(tmp_path):
    """The flexible ascent with a gust, two load stations and the frequency-response probe
    at max qbar, written and read back by the report.

    References: (1) the predicted loop is margins' sampled loop built here from the same
    vehicle-model functions (``flight_points`` at the flown conditions of the window's
    centre, ``autopilot_at``, ``discrete_loop``): equal to rounding (1e-9 dB); (2) the
    identified response agrees with it within issue 24's 1 dB and 5 deg (measured 0.42 dB,
    2.5 deg); (3) every peak of the loads table is ``max |x|`` of its dataset computed here
    from the file, to the table's printed digits; (4) the figures are PNG images."""
    import launcher_cli.analyses.trajectory as traj
    from launcher_cli.config import load_config
    from launcher_cli.io.report import Section
    from launcher_cli.io.report_sections import read_trajectory
    from launcher_cli.model.flexible import SampledSolution, conditions_along
    from launcher_cli.model.flight_point import flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.pitch_loop import discrete_loop

    om = [2.0, 3.5, 5.0]
    lc = load_config(CONFIGS / "launcher.yaml", [
        "mission.guidance.upper_pitch_rate_deg_s=-0.18", "analyses.trajectory.rtol=1e-6",
        "analyses.trajectory.output_interval_s=5.0", "analyses.trajectory.model=flexible",
        "analyses.trajectory.flexible.n_modes=2", "analyses.trajectory.flexible."
        "mode_interval_s=20", "analyses.trajectory.flexible.load_stations_m=[10.0, 20.0]",
        "analyses.trajectory.flexible.gust={time_s: 30.0, duration_s: 2.0, east_m_s: 10.0}",
        f"analyses.trajectory.excitation={{start_s: 45, end_s: 57, frequencies_rad_s: {om}, "
        "amplitude_deg: 0.1}"])
    out = traj.run(lc)
    run = out.payload[0].flex
    st = lc.config.analyses.trajectory.flexible
    c = conditions_along(run.model.rigid, SampledSolution(run.time, run.y[:, :15]),
                         np.array([51.0]))
    fp = flight_points(lc.config, c, st.n_modes, st.element_length_m, st.slosh)[0]
    ref = discrete_loop(fp, autopilot_at(lc.config, fp)).response(np.array(om))
    path = write_results(out, tmp_path / "launcher", "analyses: {trajectory: {flexible: "
                         "{gust: {time_s: 30.0, duration_s: 2.0}}}}\n", "lvdyn trajectory")
    sec = Section("trajectory", "launcher", "launcher/trajectory.h5")
    with h5py.File(path, "r") as f:
        w = f["/trajectory/frequency_response"]
        assert w["predicted_gain_db"].attrs["units"] == "dB"
        assert w["predicted_curve/omega"].attrs["units"] == "rad s-1"
        np.testing.assert_allclose(w["predicted_gain_db"][()], 20 * np.log10(np.abs(ref)),
                                   atol=1e-9)
        dg = w["gain_db"][()] - w["predicted_gain_db"][()]
        dp = np.degrees(np.angle(run.frequency_response.response / ref))
        assert np.abs(dg).max() < 1.0 and np.abs(dp).max() < 5.0
        x = f["/trajectory/flex"]
        peaks = {"peak q-alpha": f"{np.abs(x['q_alpha'][()]).max() / 1e3:.2f} kPa rad",
                 "peak fin rate": f"{np.degrees(np.abs(x['fin_rate'][()]).max()):.1f} deg/s",
                 "peak bending moment at 20 m":
                     f"{np.abs(x['bending_moment'][:, 1]).max() / 1e3:.1f} kN m"}
        read_trajectory(f, sec)
    loads = next(t for t in sec.tables if t.caption.startswith("Flexible stage 1: loads"))
    got = {r[0]: r[1] for r in loads.rows}
    for k, v in peaks.items():
        assert got[k] == v, k
    assert any(r[0].startswith("peak slosh angle, tank 2") for r in loads.rows)
    fr = next(t for t in sec.tables if t.caption.startswith("Frequency-response probe"))
    assert [float(r[3]) for r in fr.rows] == pytest.approx(dg, abs=0.006)
    assert any(f"within {np.abs(dg).max():.2f} dB" in n for n in sec.notes)
    figs = [g for g in sec.figures if "predicted loop" in g.caption or "q-alpha" in g.caption]
    assert len(figs) == 2
    for g in figs:
        assert mpimg.imread(io.BytesIO(base64.b64decode(g.uri.split(",", 1)[1]))).ndim == 3
