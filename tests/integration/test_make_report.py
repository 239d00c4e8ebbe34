"""`make report`'s rules (against a copy of the configs and a temporary results folder, with
``make -n``: nothing is run) and ``scripts/run_all.sh`` (with a stand-in lvdyn that records
its calls)."""

from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ..conftest import ROOT

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")

PLAN = {("modes", "avum"), ("hopf-locus", "avum"), ("modes", "launcher"),
        ("trajectory", "launcher"), ("margins", "launcher"), ("filter-opt", "launcher"),
        ("sdre-fos-sim", "launcher"), ("sdre-fos-sim", "sdre_benchmark")}
# one spelling: the command names its results file (launcher_cli/registry.py)
FILES = {"modes": "modes.h5", "hopf-locus": "hopf-locus.h5", "trajectory": "trajectory.h5",
         "margins": "margins.h5", "filter-opt": "filter-opt.h5",
         "sdre-fos-sim": "sdre-fos-sim.h5"}


@pytest.fixture
def tree(tmp_path):
    cfg = tmp_path / "configs"
    shutil.copytree(ROOT / "configs", cfg)
    return cfg, tmp_path / "results"


def make_plan(cfg: Path, results: Path, *what_if: str) -> tuple[set[tuple[str, str]], bool]:
    """The analyses `make report` would run, and whether it would rebuild the page
    (``what_if``: files make takes as just modified, ``make -W``)."""
    w = [a for f in what_if for a in ("-W", f)]
    r = subprocess.run(["make", "-n", "--no-print-directory", *w, "report",
                        f"RESULTS={results}", f"CONFIG_DIR={cfg}"], cwd=ROOT,
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    runs = {(m.group(1), Path(m.group(2)).stem)
            for m in re.finditer(r"/lvdyn (\S+) (\S+\.yaml) --out", r.stdout)}
    return runs, "lvdyn report" in r.stdout


def set_time(path: Path, t: float) -> None:
    os.utime(path, (t, t))


def fresh(cfg: Path, results: Path) -> None:
    """Every results file and the page up to date: dated now, the config copies long ago
    (a changed input is then given to make as ``-W FILE``: nothing is dated in the future)."""
    now = time.time()
    for p in cfg.rglob("*.yaml"):
        set_time(p, now - 1000)
    for sub, stem in PLAN:
        p = results / stem / FILES[sub]
        p.parent.mkdir(parents=True, exist_ok=True)
        p.touch()
        set_time(p, now)
    page = results / "report" / "index.html"
    page.parent.mkdir(parents=True, exist_ok=True)
    page.touch()
    set_time(page, now)


def test_make_report_reruns_only_what_a_changed_config_feeds(tree):
    cfg, results = tree
    runs, page = make_plan(cfg, results)             # nothing there yet: everything
    assert runs == PLAN and page
    fresh(cfg, results)
    assert make_plan(cfg, results) == (set(), False)
    # a mission file: only its own analyses
    assert make_plan(cfg, results, str(cfg / "sdre_benchmark.yaml")) == (
        {("sdre-fos-sim", "sdre_benchmark")}, True)
    assert make_plan(cfg, results, str(cfg / "avum.yaml")) == (
        {("modes", "avum"), ("hopf-locus", "avum")}, True)
    # an included vehicle file: the configs that include it, directly or not
    assert make_plan(cfg, results, str(cfg / "vehicles" / "small_solid.yaml"))[0] == {
        ("modes", "launcher"), ("trajectory", "launcher"), ("margins", "launcher"),
        ("filter-opt", "launcher"), ("sdre-fos-sim", "launcher")}
    assert make_plan(cfg, results, str(cfg / "vehicles" / "avum_module.yaml"))[0] == \
        PLAN - {("sdre-fos-sim", "sdre_benchmark")}          # in both vehicles
    # a changed modification time, as `touch` leaves it
    set_time(cfg / "avum.yaml", time.time() - 1)
    set_time(results / "avum" / "modes.h5", time.time() - 2)
    set_time(results / "avum" / "hopf-locus.h5", time.time() - 2)
    assert make_plan(cfg, results) == ({("modes", "avum"), ("hopf-locus", "avum")}, True)
    # a missing results file: that analysis only
    fresh(cfg, results)
    (results / "avum" / "hopf-locus.h5").unlink()
    assert make_plan(cfg, results) == ({("hopf-locus", "avum")}, True)


def test_make_report_source_changes(tree):
    cfg, results = tree
    fresh(cfg, results)
    # the report's code and template: the page only; an analysis source: every analysis
    assert make_plan(cfg, results, "launcher_cli/io/report.py") == (set(), True)
    assert make_plan(cfg, results, "launcher_cli/io/templates/report.html.j2") == (set(), True)
    assert make_plan(cfg, results, "launcher_cli/physics/beam.py") == (PLAN, True)


FAKE_LVDYN = """#!/usr/bin/env bash
echo "$*" >> "$LVDYN_LOG"
if [[ ${2:-} == --help ]]; then
  if [[ $1 == hopf-locus ]]; then echo "  --fail-on-violation  exit 3 when a requirement fails"; fi
  exit 0
fi
if [[ "$1 $2" == "${FAIL_AT:-}" ]]; then exit 3; fi
exit 0
"""


def run_all(tmp_path: Path, *args: str, fail_at: str = "") -> tuple[int, list[str]]:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    fake = bin_dir / "lvdyn"
    fake.write_text(FAKE_LVDYN)
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    log = tmp_path / "calls.log"
    log.unlink(missing_ok=True)
    env = dict(os.environ, LVDYN_LOG=str(log), FAIL_AT=fail_at,
               PATH=f"{bin_dir}:{Path(sys.executable).parent}:{os.environ['PATH']}")
    r = subprocess.run(["bash", str(ROOT / "scripts" / "run_all.sh"), *args], env=env,
                       capture_output=True, text=True, check=False)
    calls = [c for c in log.read_text().splitlines() if "--help" not in c] \
        if log.exists() else []
    return r.returncode, calls


def test_run_all_passes_fail_on_violation_and_stops_at_the_first_failure(tmp_path):
    out = str(tmp_path / "res")
    rc, calls = run_all(tmp_path, "--fail-on-violation", out)
    assert rc == 0
    got = {(c.split()[0], Path(c.split()[1]).stem) for c in calls}
    assert got == PLAN and len(calls) == len(PLAN)
    for c in calls:
        stem = Path(c.split()[1]).stem
        assert f"--out {out}/{stem}" in c
        # passed through to the analyses that take it, and only to them
        assert ("--fail-on-violation" in c) == c.startswith("hopf-locus ")
        # margins, filter-opt and the launcher's SDRE plant read this run's trajectory
        # instead of flying the ascent again
        assert ("--trajectory " in c) == (c.startswith(("margins ", "filter-opt ")) or
                                          c.startswith("sdre-fos-sim configs/launcher.yaml"))
    rc, calls = run_all(tmp_path, out)
    assert rc == 0 and not any("--fail-on-violation" in c for c in calls)
    rc, calls = run_all(tmp_path, out, fail_at="modes configs/launcher.yaml")
    assert rc == 3                                   # the analysis' own exit code
    assert calls[-1].startswith("modes configs/launcher.yaml")
    assert not any(c.startswith("trajectory") for c in calls)
