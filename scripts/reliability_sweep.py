#!/usr/bin/env python3
"""Reliability sweep (issue 25): bad, edge and fault cases through the CLI, as a new user.

Not part of the test suite.  Every case runs ``lvdyn`` (the entry point beside this
interpreter) as a subprocess and records the command, the exit code, whether stderr is
one clear line naming the file / key / line or the ``--set``, and what is left on disk;
each case is then classified against the contract, docs/errors.md ("Errors, exit codes
and limits", the README's exit-code table points there):

- **clear**: the exit code the contract gives, stderr one line (no traceback, no "this
  is a bug") that contains what names the problem (the file, the key, the ``--set``, the
  option), nothing partial left and no special file replaced;
- **unclear**: the right exit code, but more than one line (a usage box, a warning) or a
  line that does not name the problem;
- **wrong**: another exit code (an internal error, exit 0 on bad input, a crash), a
  traceback, a partial file left behind, a special file replaced.

Usage::

    .venv/bin/python scripts/reliability_sweep.py [--jobs 2] [--only CLASS] [--json FILE]

Cheap configurations throughout (one modes slice on a coarse mesh, margins on a one-row
flight-point table, short ascents): the whole sweep takes a few minutes on 2 cores.  The
full-disk cases mount a small tmpfs and need root (skipped, with the reason, otherwise).
Device-node cases use a node made with ``mknod`` in a temporary directory (the same
character device as /dev/full), never /dev/full itself: a regression would otherwise
replace the machine's device.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import textwrap
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
LAUNCHER = str(CONFIGS / "launcher.yaml")
AVUM = str(CONFIGS / "avum.yaml")
SDRE = str(CONFIGS / "sdre_benchmark.yaml")
LVDYN = str(Path(sys.executable).parent / "lvdyn")

FAST_MODES = ["--set", "analyses.modes.times_s=[0.0]",
              "--set", "analyses.modes.element_length_m=0.5"]
TABLE = ("analyses.margins.flight_points={time_s: [72.0], velocity_m_s: [938.0], "
         "dynamic_pressure_Pa: [45000.0], mach: [2.9]}")
CHEAP_MARGINS = ["--set", TABLE, "--set", "analyses.margins.times_s=null",
                 "--set", "analyses.margins.discrete=false"]
ASCENT = ["--set", "mission.guidance.upper_pitch_rate_deg_s=-0.18",
          "--set", "analyses.trajectory.rtol=1e-6",
          "--set", "analyses.trajectory.output_interval_s=2.0"]


@dataclass
class Case:
    cls: str                       # the class (or "r1-..." for the first round)
    name: str
    argv: list[str]                # after "lvdyn"
    rc: tuple[int, ...] = (2,)     # exit codes the contract gives
    needles: tuple[str, ...] = ()  # what the one line must name
    out: Path | None = None        # a directory that must hold nothing new afterwards
    keep: tuple[str, ...] = ()     # names in ``out`` that are allowed (were there before)
    stderr_lines: int | None = 1   # 1: one line; 0: nothing; None: not judged
    check: Callable[[subprocess.CompletedProcess], str | None] | None = None  # extra: why wrong
    setup: Callable[[], None] | None = None
    stdin: str | None = None
    timeout: float = 300
    skip: str | None = None
    result: dict[str, Any] = field(default_factory=dict)


def run(argv: list[str], timeout: float = 300, **kw: Any) -> subprocess.CompletedProcess:
    return subprocess.run([LVDYN, *argv], capture_output=True, text=True, timeout=timeout,
                          check=False, **kw)


def left(d: Path | None) -> list[str]:
    if d is None or not d.exists():
        return []
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def judge(c: Case, r: subprocess.CompletedProcess) -> tuple[str, str]:
    """(verdict, why) of a finished case."""
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    rest = [x for x in left(c.out) if x.split("/")[0] not in c.keep]
    c.result["left"] = rest
    if "Traceback" in r.stderr:
        return "wrong", "a traceback"
    if r.returncode not in c.rc:
        if "this is a bug" in r.stderr:
            return "wrong", f"exit {r.returncode} (internal error), wanted {c.rc}"
        return "wrong", f"exit {r.returncode}, wanted {c.rc}"
    if rest:
        return "wrong", f"left on disk: {rest[:4]}"
    if c.check is not None:
        why = c.check(r)
        if why:
            return "wrong", why
    if "this is a bug" in r.stderr:
        return "wrong", "reported as an internal error"
    if c.stderr_lines is not None and len(lines) != c.stderr_lines:
        return "unclear", f"{len(lines)} stderr lines, wanted {c.stderr_lines}"
    if lines and c.needles:
        missing = [n for n in c.needles if not any(n in ln for ln in lines)]
        if missing:
            return "unclear", f"the line does not name {missing}"
    return "clear", ""


def execute(c: Case) -> Case:
    if c.skip:
        c.result.update(verdict="skipped", why=c.skip, rc=None, stderr="")
        return c
    if c.setup is not None:
        c.setup()
    t0 = time.monotonic()
    try:
        r = run(c.argv, timeout=c.timeout, input=c.stdin)
    except subprocess.TimeoutExpired:
        c.result.update(verdict="wrong", why=f"no answer within {c.timeout} s", rc=None,
                        stderr="", seconds=c.timeout)
        return c
    verdict, why = judge(c, r)
    c.result.update(verdict=verdict, why=why, rc=r.returncode,
                    stderr=r.stderr.strip()[:600], seconds=round(time.monotonic() - t0, 1))
    return c


# --- fixtures made once ----------------------------------------------------------------------

class Work:
    def __init__(self, base: Path) -> None:
        self.base = base
        self.n = 0

    def dir(self, stem: str = "c") -> Path:
        self.n += 1
        d = self.base / f"{stem}{self.n:03d}"
        d.mkdir(parents=True)
        return d

    def fresh(self, stem: str = "o") -> Path:
        """A path for an --out directory that does not exist yet."""
        self.n += 1
        return self.base / f"{stem}{self.n:03d}"


def make_results(w: Work) -> dict[str, Path]:
    """A real modes file (avum, one slice) and a real trajectory file (short ascent)."""
    files = {}
    d = w.dir("modes")
    r = run(["modes", AVUM, "--out", str(d), *FAST_MODES, "--no-plots", "-q"])
    assert r.returncode == 0, r.stderr
    files["modes"] = d / "modes.h5"
    d = w.dir("traj")
    r = run(["trajectory", LAUNCHER, "--out", str(d), "--no-plots", "-q", *ASCENT])
    assert r.returncode == 0, r.stderr
    files["trajectory"] = d / "trajectory.h5"
    return files


def damaged(w: Work, files: dict[str, Path]) -> dict[str, Path]:
    """Damaged, foreign and future copies of the results files, each ``trajectory.h5`` in
    a folder of its own (for report)."""
    import h5py

    src = files["trajectory"]
    out: dict[str, Path] = {}

    def slot(kind: str) -> Path:
        d = w.dir(f"bad-{kind}-")
        out[kind] = d / "trajectory.h5"
        return out[kind]

    slot("truncated").write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    raw = bytearray(src.read_bytes())
    for i in range(4096, min(len(raw), 4096 + 8192)):
        raw[i] = 0xFF
    slot("corrupted").write_bytes(bytes(raw))
    slot("empty").write_bytes(b"")
    slot("text").write_text("not hdf5\n")
    p = slot("format99")
    shutil.copy(src, p)
    with h5py.File(p, "a") as f:
        f.attrs["format_version"] = "99.0"
    p = slot("foreign")
    with h5py.File(p, "w") as f:
        f["x"] = [1.0, 2.0]
    p = slot("nogroup")
    with h5py.File(p, "w") as f:
        f.attrs["filetype"] = "lvdyn/trajectory"
        f.attrs["format_version"] = "2.0"
        f.create_dataset("/provenance/config_yaml", data="vehicle: {}\n",
                         dtype=h5py.string_dtype())
    p = slot("noprov")
    shutil.copy(src, p)
    with h5py.File(p, "a") as f:
        del f["/provenance"]
    p = slot("badyaml")
    shutil.copy(src, p)
    with h5py.File(p, "a") as f:
        del f["/provenance/config_yaml"]
        f.create_dataset("/provenance/config_yaml", data="vehicle: [unclosed\n",
                         dtype=h5py.string_dtype())
    p = slot("timeflat")
    shutil.copy(src, p)
    with h5py.File(p, "a") as f:
        f["/trajectory/time"][3] = f["/trajectory/time"][2]
    p = slot("nan")
    shutil.copy(src, p)
    with h5py.File(p, "a") as f:
        names = [k for k in f["/trajectory"] if k != "time"
                 and isinstance(f["/trajectory"][k], h5py.Dataset)
                 and f["/trajectory"][k].dtype.kind == "f"]
        f["/trajectory"][names[0]][1] = float("nan")
    p = slot("wrongtype")
    shutil.copy(files["modes"], p)          # a modes file named trajectory.h5
    return out


def still(path: Path, kind: str) -> Callable[[subprocess.CompletedProcess], str | None]:
    """A check that ``path`` is still the special file it was."""
    tests = {"fifo": stat.S_ISFIFO, "chardev": stat.S_ISCHR, "symlink": stat.S_ISLNK,
             "dir": stat.S_ISDIR, "socket": stat.S_ISSOCK}

    def check(r: subprocess.CompletedProcess) -> str | None:
        try:
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            return f"{path.name} was removed"
        return None if tests[kind](mode) else f"{path.name} ({kind}) was replaced"
    return check


def make_special(p: Path, kind: str) -> None:
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "chardev":
        os.mknod(p, 0o666 | stat.S_IFCHR, os.makedev(1, 7))      # as /dev/full
    elif kind == "symlink":
        target = p.parent / f"{p.name}.target"
        target.write_text("the user's file\n")
        os.symlink(target, p)
    elif kind == "dir":
        p.mkdir()
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(p))
        s.close()


# --- the cases -------------------------------------------------------------------------------

def first_round(w: Work) -> list[Case]:
    cs: list[Case] = []
    for key in ["vehicle.foo", "vehicle.stages.0.foo", "vehicle.autopilot.foo", "mission.foo",
                "mission.guidance.foo", "analyses.foo", "analyses.modes.foo",
                "analyses.margins.foo", "analyses.hopf.foo", "analyses.trajectory.foo",
                "analyses.filter_opt.foo", "analyses.margins.requirements.foo"]:
        cs.append(Case("r1-unknown-key", key, ["validate", LAUNCHER, "--set", f"{key}=1"],
                       needles=(f"--set {key}=1", "unknown key")))
    d = w.dir("typo")
    (d / "typo.yaml").write_text("vehicle: " + str(CONFIGS / "vehicles/small_solid.yaml")
                                 + "\nanalyses:\n  modes:\n    n_mode: 4\n")
    cs.append(Case("r1-unknown-key", "misspelt key in a file",
                   ["validate", str(d / "typo.yaml")], needles=("typo.yaml", "line 4",
                                                                "n_mode")))
    for setting, key in [("analyses.modes.n_modes=true", "n_modes"),
                         ("analyses.modes.n_modes='4'", "n_modes"),
                         ("analyses.modes.n_modes=4.5", "n_modes"),
                         ("analyses.modes.times_s=abc", "times_s"),
                         ("vehicle.payload.mass_kg='100'", "mass_kg"),
                         ("vehicle.structural_damping_ratio=[1]", "structural_damping_ratio"),
                         ("analyses.hopf.grid=null", "grid"),
                         ("mission.launch_site.latitude_deg=north", "latitude_deg"),
                         ("analyses.trajectory.model=elastic", "model"),
                         ("analyses.margins.vertices=3", "vertices"),
                         ("vehicle.stages=5", "stages"),
                         ("analyses.margins.times_s={a: 1}", "times_s")]:
        cs.append(Case("r1-wrong-type", setting, ["validate", LAUNCHER, "--set", setting],
                       needles=(f"--set {setting}", key)))
    missing = str(w.base / "missing.yaml")
    for cmd in ["validate", "modes", "margins", "trajectory", "hopf-locus", "sdre-fos-sim",
                "filter-opt"]:
        o = w.fresh()
        argv = [cmd, missing] + ([] if cmd == "validate" else ["--out", str(o)])
        cs.append(Case("r1-missing-file", f"{cmd} missing config", argv,
                       needles=("missing.yaml",), out=o))
    cs.append(Case("r1-missing-file", "show missing file",
                   ["show", str(w.base / "none.h5")], needles=("none.h5",)))
    cs.append(Case("r1-missing-file", "compare missing dirs",
                   ["compare", str(w.base / "nA"), str(w.base / "nB")], needles=("nA",)))
    cs.append(Case("r1-missing-file", "report missing dir",
                   ["report", str(w.base / "nR")], needles=("nR",), out=w.base / "nR"))
    o = w.fresh()
    cs.append(Case("r1-missing-file", "margins --trajectory missing",
                   ["margins", LAUNCHER, "--trajectory", str(w.base / "nt.h5"), "--out",
                    str(o), *CHEAP_MARGINS], needles=("nt.h5",), out=o))
    d = w.dir("inc")
    (d / "m.yaml").write_text("vehicle: nope.yaml\n")
    cs.append(Case("r1-missing-file", "missing include", ["validate", str(d / "m.yaml")],
                   needles=("nope.yaml",)))
    cs.append(Case("r1-missing-file", "config is a directory", ["validate", str(d)],
                   needles=(str(d),)))
    for setting, needle in [("noequals", "noequals"), ("=5", "=5"),
                            ("a..b=1", "a..b"), ("vehicle.stages.99.name=x", "99"),
                            ("vehicle.stages.-1.name=x", "-1"),
                            ("analyses.modes.times_s=[1,", "times_s"),
                            ("vehicle.stages.x.name=y", "stages"),
                            ("analyses.modes.n_modes=", "n_modes"),
                            ("analyses.modes.times_s=[1, 2]]", "times_s")]:
        cs.append(Case("r1-set-syntax", setting, ["validate", LAUNCHER, "--set", setting],
                       needles=(needle,)))
    return cs


def special_files(w: Work) -> list[Case]:
    cs: list[Case] = []
    for kind in ["fifo", "chardev", "symlink", "dir", "socket"]:
        d = w.dir(f"sp-{kind}-")
        res = d / "res"
        shutil.copytree(w.base / "modes001", res / "m")
        p = d / "summary.json"
        make_special(p, kind)
        cs.append(Case("1-special-file", f"report --summary {kind}",
                       ["report", str(res), "--summary", str(p), "--out",
                        str(d / "page.html")],
                       needles=(str(p),), check=still(p, kind)))
        d = w.dir(f"sp-{kind}-")
        shutil.copytree(w.base / "modes001", d / "m")
        p = d / "page.html"
        make_special(p, kind)
        cs.append(Case("1-special-file", f"report --out {kind}",
                       ["report", str(d), "--out", str(p)], needles=(str(p),),
                       check=still(p, kind)))
        o = w.dir(f"sp-{kind}-")
        p = o / "modes.h5"
        make_special(p, kind)
        cs.append(Case("1-special-file", f"modes --out with modes.h5 a {kind}",
                       ["modes", AVUM, "--out", str(o), *FAST_MODES, "--no-plots"],
                       needles=(str(p),), out=o, keep=("modes.h5", "modes.h5.target"),
                       check=still(p, kind)))
        o = w.dir(f"sp-{kind}-")
        p = o / "modes_shapes.png"
        make_special(p, kind)
        cs.append(Case("1-special-file", f"modes plot path a {kind}",
                       ["modes", AVUM, "--out", str(o), *FAST_MODES], needles=(str(p),),
                       out=o, keep=(p.name, p.name + ".target"), check=still(p, kind)))
        o = w.dir(f"sp-{kind}-")
        p = o / "margins_campaign.h5"
        make_special(p, kind)
        cs.append(Case("1-special-file", f"campaign file a {kind}",
                       ["margins", LAUNCHER, "--out", str(o), *CHEAP_MARGINS,
                        "--monte-carlo", "2", "--workers", "1", "--no-plots"],
                       needles=(str(p),), out=o, keep=(p.name, p.name + ".target"),
                       check=still(p, kind)))
    o = w.dir("outfile")
    (o / "f").write_text("x")
    cs.append(Case("1-special-file", "--out is a regular file",
                   ["modes", AVUM, "--out", str(o / "f"), *FAST_MODES],
                   needles=(str(o / "f"),), out=o, keep=("f",)))
    cs.append(Case("1-special-file", "--out under /proc",
                   ["modes", AVUM, "--out", "/proc/lvdyn-sweep", *FAST_MODES],
                   needles=("/proc/lvdyn-sweep",)))
    cs.append(Case("1-special-file", "--out ''", ["modes", AVUM, "--out", "", *FAST_MODES],
                   needles=("--out",)))
    return cs


def full_disk(w: Work) -> list[Case]:
    why = None
    if os.geteuid() != 0:
        why = "mounting a tmpfs needs root"
    mnt = w.dir("tmpfs")
    if why is None:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=12k", "tmpfs", str(mnt)],
                           capture_output=True, text=True, check=False)
        if r.returncode != 0:
            why = f"mount -t tmpfs refused: {r.stderr.strip()}"
    names = ["modes into a 12 KiB tmpfs", "report page into a full tmpfs",
             "campaign into a full tmpfs", "campaign resumed after space was freed"]
    if why:
        return [Case("2-full-disk", n, [], skip=why) for n in names]
    W.mounts.append(mnt)
    cs = [Case("2-full-disk", names[0], ["modes", AVUM, "--out", str(mnt / "o"),
                                         *FAST_MODES, "--no-plots"],
               rc=(1,), needles=(str(mnt / "o" / "modes.h5"), "No space left"), out=mnt)]
    d = w.dir("fd-res")
    shutil.copytree(w.base / "modes001", d / "m")

    def fill() -> None:
        try:
            with open(mnt / "filler", "wb") as f:
                while True:
                    f.write(b"\0" * 4096)
                    f.flush()
        except OSError:
            pass

    cs.append(Case("2-full-disk", names[1], ["report", str(d), "--out", str(mnt / "p.html")],
                   rc=(1,), needles=("p.html", "No space left"), out=mnt, keep=("filler",),
                   setup=fill))
    mnt2 = w.dir("tmpfs")
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt2)], check=True)
    W.mounts.append(mnt2)
    camp = ["margins", LAUNCHER, "--out", str(mnt2 / "c"), *CHEAP_MARGINS, "--monte-carlo",
            "12", "--workers", "1", "--chunk", "2", "--no-plots", "-q"]

    def fill2() -> None:
        (mnt2 / "c").mkdir()
        try:
            with open(mnt2 / "filler", "wb") as f:
                f.write(b"\0" * (256 - 40) * 1024)
        except OSError:
            pass

    def free_partial(r: subprocess.CompletedProcess) -> str | None:
        partial = mnt2 / "c" / "margins_campaign.partial.h5"
        if r.returncode == 1 and not partial.exists() and any((mnt2 / "c").iterdir()):
            return "a failed campaign left files but no resumable partial file"
        return None

    cs.append(Case("2-full-disk", names[2], camp, rc=(1,), needles=("No space left",),
                   setup=fill2, check=free_partial))

    def free() -> None:
        (mnt2 / "filler").unlink(missing_ok=True)

    def resumed(r: subprocess.CompletedProcess) -> str | None:
        return None if (mnt2 / "c" / "margins_campaign.h5").exists() else "no campaign file"

    # a campaign that failed writing its header has nothing to resume: exit 2 saying so
    cs.append(Case("2-full-disk", names[3], [*camp, "--resume"], rc=(0, 2), stderr_lines=None,
                   setup=free, check=lambda r: resumed(r) if r.returncode == 0 else None))
    return cs


SIZES = [  # (config, key, value one past the limit, what the line names besides the --set)
    (LAUNCHER, "analyses.modes.element_length_m", "1e-6", "20,000"),
    (LAUNCHER, "analyses.modes.n_modes", "51", "50"),
    (LAUNCHER, "analyses.modes.times_s", "[" + ", ".join(str(float(i)) for i in range(501))
     + "]", "500"),
    (LAUNCHER, "analyses.margins.times_s", "[" + ", ".join(str(float(i % 100))
                                                           for i in range(501)) + "]", "500"),
    (LAUNCHER, "analyses.margins.plot_times_s", "[" + ", ".join(
        str(float(i % 100)) for i in range(501)) + "]", "500"),
    (LAUNCHER, "analyses.trajectory.flight_condition_times_s", "[" + ", ".join(
        str(float(i)) for i in range(501)) + "]", "500"),
    (LAUNCHER, "vehicle.autopilot.sample_rate_hz", "1e9", "10000"),
    (LAUNCHER, "analyses.margins.monte_carlo", "100001", "100000"),
    (LAUNCHER, "analyses.margins.n_modes", "21", "20"),
    (LAUNCHER, "analyses.margins.max_vertices", "4097", "4096"),
    (LAUNCHER, "analyses.margins.verify", "1000001", "1000000"),
    (LAUNCHER, "analyses.margins.refine_levels", "5", "4"),
    (LAUNCHER, "analyses.margins.slice_spacing_s", "61", "60"),
    (LAUNCHER, "analyses.margins.slice_spacing_s", "1e-9", "slice"),
    (LAUNCHER, "analyses.margins.vertex_corners",
     "[" + ", ".join(f"c{i}" for i in range(11)) + "]", "10"),
    (LAUNCHER, "analyses.trajectory.max_step_s", "1e-9", "0.001"),
    (LAUNCHER, "analyses.trajectory.output_interval_s", "1e-6", "0.01"),
    (LAUNCHER, "analyses.trajectory.flight_condition_interval_s", "1e-3", "0.5"),
    (LAUNCHER, "analyses.trajectory.flexible.n_modes", "100000", "n_modes"),
    (LAUNCHER, "analyses.trajectory.flexible.steps_per_sample", "1000000000",
     "steps_per_sample"),
    (LAUNCHER, "analyses.trajectory.flexible.element_length_m", "1e-6", "0.01"),
    (LAUNCHER, "analyses.trajectory.flexible.mode_interval_s", "1e-9", "mode_interval_s"),
    (AVUM, "analyses.hopf.grid", "402", "401"),
    (AVUM, "analyses.hopf.seed_grid", "202", "201"),
    (AVUM, "analyses.hopf.max_points", "100001", "100000"),
    (AVUM, "analyses.hopf.simulation_points", "1000001", "1000000"),
    (SDRE, "analyses.sdre_fos.duration_s", "1e5", "2,000,000"),
    (SDRE, "analyses.sdre_fos.subintervals", "101", "100"),
    (SDRE, "analyses.sdre_fos.dispersion.n", "10001", "10000"),
    (LAUNCHER, "analyses.filter_opt.popsize", "101", "100"),
    (LAUNCHER, "analyses.filter_opt.maxiter", "10001", "10000"),
    (LAUNCHER, "analyses.filter_opt.polish_maxiter", "10001", "10000"),
    (LAUNCHER, "analyses.filter_opt.n_sections", "7", "6"),
    (LAUNCHER, "analyses.filter_opt.bending_sweep_points", "22", "21"),
    (LAUNCHER, "analyses.filter_opt.pareto.pop_size", "1001", "1000"),
    (LAUNCHER, "analyses.filter_opt.pareto.n_gen", "10001", "10000"),
    (LAUNCHER, "vehicle.effectors.grid_fins.count", "18", "16"),
    (LAUNCHER, "vehicle.payload.mass_kg", "1e21", "1e+20"),
]


def sizes(w: Work) -> list[Case]:
    cs: list[Case] = []
    for config, key, value, limit in SIZES:
        sets = ["--set", f"{key}={value}"]
        if key.startswith("analyses.trajectory.flexible"):
            sets += ["--set", "analyses.trajectory.model=flexible"]
        if key.startswith("analyses.filter_opt.pareto"):
            sets += ["--set", "analyses.filter_opt.pareto.objectives=[rigid_phase_margin, "
                     "filter_lag]"]
        cs.append(Case("3-sizes", f"{key}={value[:30]}", ["validate", config, *sets],
                       needles=(f"--set {key}", limit)))
    o = w.fresh()
    cs.append(Case("3-sizes", "flexible n_modes=100000 in a run",
                   ["trajectory", LAUNCHER, "--out", str(o), "--set",
                    "analyses.trajectory.model=flexible", "--set",
                    "analyses.trajectory.flexible.n_modes=100000", *ASCENT],
                   needles=("n_modes",), out=o, timeout=120))
    for opt, val, needle in [("--monte-carlo", "1000000000000", "--monte-carlo"),
                             ("--monte-carlo", "0", "--monte-carlo"),
                             ("--monte-carlo", "-3", "--monte-carlo"),
                             ("--workers", "0", "--workers"),
                             ("--workers", "100000000", "--workers"),
                             ("--chunk", "0", "--chunk"),
                             ("--chunk", "1000000000000", "--chunk")]:
        o = w.fresh()
        extra = [] if opt == "--monte-carlo" else ["--monte-carlo", "2"]
        # a chunk larger than N is one task (harmless): exit 0 or a refusal
        rc, lines = ((0, 2), None) if val == "1000000000000" and opt == "--chunk" else ((2,), 1)
        cs.append(Case("3-sizes", f"margins {opt} {val}", rc=rc, stderr_lines=lines,
                       argv=["margins", LAUNCHER, "--out", str(o), *CHEAP_MARGINS, *extra,
                             opt, val, "--no-plots", "-q"],
                       needles=(needle,), out=o if rc == (2,) else None, timeout=120))
    for val in ["10000000", "-1"]:
        o = w.fresh()
        cs.append(Case("3-sizes", f"margins --verify {val}",
                       ["margins", LAUNCHER, "--out", str(o), *CHEAP_MARGINS, "--verify", val,
                        "--no-plots", "-q"], needles=("--verify",), out=o))
    return cs


def seeds(w: Work) -> list[Case]:
    cs: list[Case] = []
    for cmd, extra in [("margins", CHEAP_MARGINS), ("trajectory", ASCENT),
                       ("sdre-fos-sim", [])]:
        for s in ["-5", "1e23", str(2**32), "abc"]:
            o = w.fresh()
            cfg = SDRE if cmd == "sdre-fos-sim" else LAUNCHER
            if cmd == "sdre-fos-sim":
                cfg = LAUNCHER
            cs.append(Case("4-seeds", f"{cmd} --seed {s}",
                           [cmd, cfg, "--out", str(o), *extra, "--monte-carlo", "2",
                            "--seed", s, "--no-plots", "-q"], needles=("--seed",), out=o))
    for key in ["analyses.margins.seed", "analyses.filter_opt.seed", "analyses.sdre_fos.seed"]:
        for v in ["-1", str(2**32), "1.5", "true"]:
            cs.append(Case("4-seeds", f"{key}={v}", ["validate", LAUNCHER, "--set",
                                                    f"{key}={v}"],
                           needles=(f"--set {key}={v}",)))
    o = w.fresh()
    cs.append(Case("4-seeds", "modes --seed (no campaign)",
                   ["modes", AVUM, "--out", str(o), "--seed", "3"], needles=("--seed",),
                   out=o))
    cs.append(Case("4-seeds", "sdre-fos-sim duration before the last command step",
                   ["validate", SDRE, "--set", "analyses.sdre_fos.duration_s=0.5"],
                   needles=("--set analyses.sdre_fos.duration_s", "duration_s")))
    return cs


def damaged_files(w: Work, files: dict[str, Path], bad: dict[str, Path]) -> list[Case]:
    cs: list[Case] = []
    good_dir = files["trajectory"].parent
    for kind, p in bad.items():
        cs.append(Case("4-damaged-files", f"show {kind}", ["show", str(p)],
                       rc=(0,) if kind in ("timeflat", "nan", "wrongtype") else (2,),
                       needles=(str(p),),
                       stderr_lines=0 if kind in ("timeflat", "nan", "wrongtype") else 1))
        cs.append(Case("4-damaged-files", f"compare good {kind}",
                       ["compare", str(good_dir), str(p.parent)],
                       rc=(4,) if kind in ("timeflat", "nan", "wrongtype") else (2,),
                       needles=(str(p),) if kind not in ("timeflat", "nan", "wrongtype")
                       else ("change",)))
        o = w.fresh()
        cs.append(Case("4-damaged-files", f"margins --trajectory {kind}",
                       ["margins", LAUNCHER, "--trajectory", str(p), "--out", str(o),
                        "--no-plots", "--set", "analyses.margins.times_s=[50.0]", "--set",
                        "analyses.margins.vertices=false"],
                       needles=(str(p),), out=o))
    return cs


def report_trust(w: Work, files: dict[str, Path], bad: dict[str, Path]) -> list[Case]:
    cs: list[Case] = []
    untrusted = {"truncated", "corrupted", "empty", "text", "format99", "nogroup", "noprov",
                 "badyaml", "timeflat", "nan", "foreign", "wrongtype"}
    for kind, p in bad.items():
        d = w.dir(f"rep-{kind}-")
        shutil.copytree(files["modes"].parent, d / "good")
        shutil.copytree(p.parent, d / "bad")
        summ = d / "s.json"

        def trusted(r: subprocess.CompletedProcess, summ: Path = summ) -> str | None:
            if not summ.exists():
                return "no summary written"
            s = json.loads(summ.read_text())
            if not s.get("failures"):
                return "the damaged file is not a failure in the summary"
            if s.get("all_passed"):
                return "all_passed is true"
            return None

        cs.append(Case("8-report-trust", f"report with a {kind} trajectory.h5",
                       ["report", str(d), "--summary", str(summ)], rc=(0,),
                       needles=("bad/trajectory.h5", "not trusted"),
                       check=trusted if kind in untrusted else None))
    d = w.dir("rep-empty-dir")
    cs.append(Case("8-report-trust", "report on an empty directory",
                   ["report", str(d), "--summary", str(d / "s.json")], rc=(0, 2),
                   stderr_lines=None))
    return cs


PHYSICAL = [
    (LAUNCHER, "vehicle.dispersions.slosh_mass.range_fraction=2.0", "less than 1"),
    (LAUNCHER, "vehicle.dispersions.mass={kind: truncated_normal, sigma_fraction: 0.5, "
     "truncation_sigmas: 3.0}", "mass"),
    (LAUNCHER, "analyses.margins.requirements.phase_margin_deg=-30", "phase_margin_deg"),
    (LAUNCHER, "analyses.margins.requirements.rigid_gain_margin_db=-6", "rigid_gain_margin"),
    (LAUNCHER, "analyses.margins.requirements.mode_peak_gain_db=6", "mode_peak_gain_db"),
    (LAUNCHER, "analyses.margins.requirements.rigid_delay_margin_s=-0.1", "delay_margin"),
    (LAUNCHER, "mission.target_orbit.apogee_altitude_m=300000.0", "below perigee"),
    (LAUNCHER, "vehicle.stages[1].propellant_mass_kg=0", "propellant_mass_kg"),
    (LAUNCHER, "vehicle.sensors.imu.blend.weight[0]=2.0", "weight"),
    (LAUNCHER, "vehicle.structural_damping_ratio=5", "less than 1"),
    (LAUNCHER, "vehicle.effectors.grid_fins.count=3", "multiple of 2"),
    (LAUNCHER, "mission.guidance.pitch_rate_bounds_deg_s=[0.1, -0.6]", "pitch_rate_bounds"),
    (LAUNCHER, "analyses.filter_opt.frequency_bounds_rad_s=[200.0, 5.0]", "frequency_bounds"),
    (LAUNCHER, "analyses.filter_opt.gain_bounds_factor=[2.0, 0.5]", "gain_bounds_factor"),
    (AVUM, "analyses.hopf.path=[{eps: [0.9, 0.9]}, {eps: [0.9, 0.2]}, {eps: [0.9, 0.6]}]",
     "path"),
    (AVUM, "vehicle.upper_module.tanks[1].bottom_station_m=6.2", "tanks"),
    (LAUNCHER, "analyses.margins.flight_points={time_s: [10.0], velocity_m_s: [534.0], "
     "dynamic_pressure_Pa: [4e4], mach: [50.0]}", "speed of sound"),
    (LAUNCHER, "vehicle.payload.mass_kg=-100", "mass_kg"),
    (LAUNCHER, "vehicle.stages[0].structure.EI_N_m2[0]=-1", "EI_N_m2"),
    (LAUNCHER, "mission.launch_site.latitude_deg=100", "latitude_deg"),
    (LAUNCHER, "mission.target_orbit.inclination_deg=200", "inclination_deg"),
    (LAUNCHER, "mission.target_orbit.perigee_altitude_m=-7000000", "perigee_altitude_m"),
    (LAUNCHER, "vehicle.autopilot.sample_rate_hz=0", "sample_rate_hz"),
    (LAUNCHER, "vehicle.autopilot.sample_rate_hz=-50", "sample_rate_hz"),
    (LAUNCHER, "analyses.modes.times_s=[-5.0]", "times_s"),
    (LAUNCHER, "analyses.modes.times_s=[1e6]", "times_s"),
    (LAUNCHER, "analyses.margins.times_s=[1e6]", "times_s"),
    (LAUNCHER, "vehicle.payload.mass_kg=nan", "mass_kg"),
    (LAUNCHER, "vehicle.payload.mass_kg=.inf", "mass_kg"),
    (LAUNCHER, "analyses.margins.mode_band=0", "mode_band"),
]

CROSS = [
    ("vehicle.aerodynamics.mach[2]=0.5", "mach must be strictly increasing"),
    ("vehicle.stages[0].grain.aft_station_m=40", "must lie in the stage"),
    ("vehicle.dispersion_correlations=[{a: mass, b: normal_force_slope, rho: 0.9}, "
     "{a: normal_force_slope, b: control_effectiveness, rho: 0.9}, {a: mass, b: "
     "control_effectiveness, rho: -0.9}]", "positive definite"),
    ("vehicle.dispersion_correlations=[{a: mass, b: nosuch, rho: 0.5}]", "'nosuch'"),
    ("vehicle.autopilot.gains.time_s[3]=25.0", "time_s must be strictly increasing"),
    ("vehicle.stages[0].motor.thrust_vac_N.time_s=[0, 5, 3, 10, 20, 30, 40, 50]", "time_s"),
    ("vehicle.sensors.imu.blend.time_s=[0.0, 0.0]", "time_s"),
]


def physical(w: Work) -> list[Case]:
    cs = [Case("5-physical", s[:60], ["validate", cfg, "--set", s],
               needles=("--set " + s.split("=")[0], n)) for cfg, s, n in PHYSICAL]
    o = w.fresh()
    cs.append(Case("5-physical", "modes run with negative payload mass",
                   ["modes", LAUNCHER, "--out", str(o), *FAST_MODES, "--set",
                    "vehicle.payload.mass_kg=-100"], needles=("mass_kg",), out=o))
    return cs


def cross_field(w: Work) -> list[Case]:
    # a check within one field names the --set at the start of its line, one across fields
    # of a mapping "(after --set ...)": either names the --set
    return [Case("6-cross-field", s[:60], ["validate", LAUNCHER, "--set", s],
                 needles=("--set " + s.split("=")[0], n)) for s, n in CROSS]


def campaigns(w: Work) -> list[Case]:
    """The campaign cases run in order (not in parallel): Ctrl-C, resume, concurrency."""
    cs: list[Case] = []
    base = ["margins", LAUNCHER, *CHEAP_MARGINS, "--no-plots", "-q"]
    o_ref = w.fresh("ref")
    cs.append(Case("7-campaign", "uninterrupted 6-sample campaign",
                   [*base, "--out", str(o_ref), "--monte-carlo", "6", "--workers", "1",
                    "--chunk", "1"], rc=(0,), stderr_lines=0))
    o = w.fresh("int")

    def ctrl_c(c: Case) -> Case:
        """SIGINT to the process group of a 2-worker campaign once a chunk is done."""
        def child() -> None:
            os.setsid()
            signal.signal(signal.SIGINT, signal.SIG_DFL)
        argv = [LVDYN, *base, "--out", str(o), "--monte-carlo", "6", "--workers", "2",
                "--chunk", "1"]
        p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             preexec_fn=child)
        chunks = o / "margins_campaign.partial.chunks"
        deadline = time.monotonic() + 240
        while p.poll() is None and time.monotonic() < deadline:
            if chunks.is_dir() and any(chunks.glob("chunk-*")):
                break
            time.sleep(0.1)
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=120)
        r = subprocess.CompletedProcess(argv, p.returncode, "", err)
        verdict, why = judge(c, r)
        c.result.update(verdict=verdict, why=why, rc=r.returncode, stderr=err.strip()[:600])
        return c

    c = Case("7-campaign", "Ctrl-C of a 2-worker campaign", [], rc=(130, 0),
             needles=("interrupted", "--resume"))
    c.result["runner"] = ctrl_c
    cs.append(c)
    cs.append(Case("7-campaign", "resume after Ctrl-C",
                   [*base, "--out", str(o), "--monte-carlo", "6", "--workers", "1",
                    "--chunk", "1", "--resume"], rc=(0,), stderr_lines=0))
    cs.append(Case("7-campaign", "compare resumed with uninterrupted",
                   ["compare", str(o_ref), str(o)], rc=(0,), stderr_lines=0))
    o2 = w.fresh("res")
    cs.append(Case("7-campaign", "--resume with nothing to resume",
                   [*base, "--out", str(o2), "--monte-carlo", "3", "--workers", "1",
                    "--resume"], rc=(0, 2), stderr_lines=None))
    o3 = w.fresh("diff")

    def interrupted_partial() -> None:
        """A partial campaign of seed 0 (killed after one chunk), to resume with seed 1."""
        def child() -> None:
            os.setsid()
            signal.signal(signal.SIGINT, signal.SIG_DFL)
        p = subprocess.Popen([LVDYN, *base, "--out", str(o3), "--monte-carlo", "6",
                              "--workers", "1", "--chunk", "1"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, preexec_fn=child)
        deadline = time.monotonic() + 240
        while p.poll() is None and time.monotonic() < deadline:
            if o3.exists() and any(any(d.glob("chunk-*")) for d in o3.iterdir()
                                   if d.is_dir()):
                break
            time.sleep(0.1)
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
        p.wait(timeout=120)

    cs.append(Case("7-campaign", "--resume with another seed is refused with advice",
                   [*base, "--out", str(o3), "--monte-carlo", "6", "--workers", "1",
                    "--seed", "1", "--resume"], needles=("delete",),
                   setup=interrupted_partial))
    o4 = w.fresh("conc")

    def concurrent(c: Case) -> Case:
        # 100 samples (about 20 s): 16 were done in 3 s, before the second run had started
        argv = [*base, "--out", str(o4), "--monte-carlo", "100", "--workers", "1",
                "--chunk", "1"]
        p = subprocess.Popen([LVDYN, *argv], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and p.poll() is None:
            if o4.exists() and any(d.is_dir() and (d / "OWNER").exists()
                                   for d in o4.iterdir()):
                break
            time.sleep(0.1)
        r = run([*argv, "--resume"])
        p.wait(timeout=600)
        verdict, why = judge(c, r)
        if p.returncode != 0:
            verdict, why = "wrong", f"the first campaign exited {p.returncode}"
        c.result.update(verdict=verdict, why=why, rc=r.returncode, stderr=r.stderr.strip())
        return c

    c = Case("7-campaign", "a second campaign into a live one", [],
             needles=("still running",))
    c.result["runner"] = concurrent
    cs.append(c)
    o5 = w.dir("stale")
    stale = o5 / ".modes.999999-0123abcd.tmp"

    def make_stale() -> None:
        stale.mkdir()
        (stale / "modes.h5").write_text("x")
        old = time.time() - 3600
        os.utime(stale, (old, old))

    def stale_gone(r: subprocess.CompletedProcess) -> str | None:
        return f"{stale.name} is still there" if stale.exists() else None

    cs.append(Case("7-campaign", "a dead run's stage is removed",
                   ["modes", AVUM, "--out", str(o5), *FAST_MODES, "--no-plots", "-q"],
                   rc=(0,), stderr_lines=0, setup=make_stale, check=stale_gone))
    return cs


def round_trip(w: Work) -> list[Case]:
    cs: list[Case] = []
    for cfg in sorted(CONFIGS.glob("*.yaml")):
        d = w.dir("rt")

        def again(r: subprocess.CompletedProcess, d: Path = d) -> str | None:
            (d / "r.yaml").write_text(r.stdout)
            r2 = run(["validate", str(d / "r.yaml")])
            if r2.returncode != 0:
                return f"the resolved config fails: {r2.stderr.strip()[:200]}"
            if r2.stdout != r.stdout:
                return "the resolved config resolves differently"
            if r2.stderr.strip():
                return f"warnings on the resolved config: {r2.stderr.strip()[:200]}"
            return None

        cs.append(Case("9-round-trip", cfg.name, ["validate", str(cfg)], rc=(0,),
                       stderr_lines=0, check=again))
    return cs


def smaller(w: Work) -> list[Case]:
    cs: list[Case] = []
    o = w.dir("stale-plots")
    (o / "modes_shapes_t999.png").write_text("old")

    def gone(r: subprocess.CompletedProcess) -> str | None:
        return "a stale plot was kept" if (o / "modes_shapes_t999.png").exists() else None

    cs.append(Case("10-smaller", "rerun removes its own stale plots",
                   ["modes", AVUM, "--out", str(o), *FAST_MODES, "-q"], rc=(0,),
                   stderr_lines=0, check=gone))
    cs.append(Case("10-smaller", "plot_times_s off the slices",
                   ["validate", LAUNCHER, "--set", "analyses.margins.plot_times_s=[33.3]"],
                   rc=(0,), stderr_lines=0))
    o = w.fresh()
    cs.append(Case("10-smaller", "margins configs/avum.yaml names margins",
                   ["margins", AVUM, "--out", str(o), "--no-plots"],
                   needles=("analyses.margins",), out=o))
    o = w.fresh()
    cs.append(Case("10-smaller", "--plot-format jpg", ["modes", AVUM, "--out", str(o),
                                                       "--plot-format", "jpg"],
                   needles=("--plot-format",), out=o))
    cs.append(Case("10-smaller", "unknown option", ["validate", LAUNCHER, "--bogus"],
                   needles=("--bogus",)))
    cs.append(Case("10-smaller", "no config argument", ["modes"], needles=("config",)))
    cs.append(Case("10-smaller", "unknown subcommand", ["modez", LAUNCHER],
                   needles=("modez",)))
    cs.append(Case("10-smaller", "compare --rtol -1", ["compare", str(w.base / "modes001"),
                                                       str(w.base / "modes001"), "--rtol",
                                                       "-1"], needles=("--rtol",)))
    cs.append(Case("10-smaller", "compare --atol nan", ["compare", str(w.base / "modes001"),
                                                        str(w.base / "modes001"), "--atol",
                                                        "nan"], needles=("--atol",)))
    cs.append(Case("10-smaller", "compare a dir with itself",
                   ["compare", str(w.base / "modes001"), str(w.base / "modes001")],
                   rc=(0,), stderr_lines=0))
    d = w.dir("bin")
    (d / "b.yaml").write_bytes(b"\x00\x01\x02\xff\xfe")
    cs.append(Case("10-smaller", "binary config", ["validate", str(d / "b.yaml")],
                   needles=("b.yaml",)))
    (d / "e.yaml").write_text("")
    cs.append(Case("10-smaller", "empty config", ["validate", str(d / "e.yaml")],
                   rc=(0, 2), stderr_lines=None))
    (d / "l.yaml").write_text("- a\n- b\n")
    cs.append(Case("10-smaller", "config that is a list", ["validate", str(d / "l.yaml")],
                   needles=("l.yaml",)))
    (d / "s.yaml").write_text("vehicle: {name: [unclosed\n")
    cs.append(Case("10-smaller", "YAML syntax error", ["validate", str(d / "s.yaml")],
                   needles=("s.yaml", "line")))
    (d / "big.yaml").write_text("# " + "x" * (5 * 2**20) + "\n")
    cs.append(Case("10-smaller", "config over 4 MB", ["validate", str(d / "big.yaml")],
                   needles=("big.yaml",)))
    (d / "dup.yaml").write_text(f"vehicle: {CONFIGS / 'vehicles/small_solid.yaml'}\n"
                                "analyses:\n  modes: {n_modes: 3}\n  modes: {n_modes: 5}\n")
    cs.append(Case("10-smaller", "duplicate key", ["validate", str(d / "dup.yaml")],
                   needles=("dup.yaml", "modes")))
    (d / "c1.yaml").write_text("vehicle: c2.yaml\n")
    (d / "c2.yaml").write_text("name: x\nstages: c1.yaml\n")
    cs.append(Case("10-smaller", "include cycle", ["validate", str(d / "c1.yaml")],
                   needles=("c1.yaml",), stderr_lines=None,
                   check=lambda r: None if len(r.stderr.strip().splitlines()) <= 3
                   else "many lines"))
    cs.append(Case("10-smaller", "stdin config '-'", ["validate", "-"], rc=(2,),
                   needles=("-",), stdin="vehicle: {}\n"))
    o = w.fresh()

    def sigterm(c: Case) -> Case:
        argv = [LVDYN, *["margins", LAUNCHER, "--out", str(o), "--monte-carlo", "3",
                         "--workers", "1", "--no-plots"]]
        p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(6)                  # loading and flying the ascent for the plan
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=120)
        r = subprocess.CompletedProcess(argv, p.returncode, "", err)
        if "--resume continues" in err:       # the plan was done: a partial file is kept
            c.out = None
        verdict, why = judge(c, r)
        c.result.update(verdict=verdict, why=why, rc=p.returncode, stderr=err.strip())
        return c

    c = Case("10-smaller", "SIGTERM while planning a campaign", [], rc=(143,),
             needles=("terminated",), out=o)
    c.result["runner"] = sigterm
    cs.append(c)
    return cs


class W:
    mounts: list[Path] = []


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", default=None, help="run the classes whose name starts so")
    ap.add_argument("--json", type=Path, default=None, help="write every case's record here")
    ap.add_argument("--keep", action="store_true", help="keep the working directory")
    args = ap.parse_args()
    base = Path(tempfile.mkdtemp(prefix="lvdyn-sweep-"))
    w = Work(base)
    t0 = time.monotonic()
    try:
        files = make_results(w)
        bad = damaged(w, files)
        groups = [first_round(w), special_files(w), sizes(w), seeds(w),
                  damaged_files(w, files, bad), report_trust(w, files, bad), physical(w),
                  cross_field(w), round_trip(w), smaller(w)]
        serial = [full_disk(w), campaigns(w)]
        parallel = [c for g in groups for c in g]
        if args.only:
            parallel = [c for c in parallel if c.cls.startswith(args.only)]
            serial = [[c for c in g if c.cls.startswith(args.only)] for g in serial]
        runnable = [c for c in parallel if "runner" not in c.result]
        special = [c for c in parallel if "runner" in c.result]
        with ThreadPoolExecutor(args.jobs) as pool:
            list(pool.map(execute, runnable))
        for c in special:
            c.result.pop("runner")(c)
        for g in serial:
            for c in g:
                if "runner" in c.result:
                    c.result.pop("runner")(c)
                else:
                    execute(c)
        cases = parallel + [c for g in serial for c in g]
    finally:
        for m in reversed(W.mounts):
            subprocess.run(["umount", str(m)], check=False)
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)
    counts = Counter(c.result["verdict"] for c in cases)
    by_class: dict[str, Counter] = {}
    for c in cases:
        by_class.setdefault(c.cls, Counter())[c.result["verdict"]] += 1
    for c in cases:
        v = c.result["verdict"]
        if v != "clear":
            print(f"[{v}] {c.cls} | {c.name} | exit {c.result.get('rc')} | {c.result['why']}"
                  f"\n    $ lvdyn {' '.join(c.argv)[:200]}"
                  f"\n    stderr: {textwrap.shorten(c.result.get('stderr', ''), 300)}")
    print()
    for cls, n in sorted(by_class.items()):
        print(f"{cls:18s} " + ", ".join(f"{k} {v}" for k, v in sorted(n.items())))
    print(f"\n{len(cases)} cases in {time.monotonic() - t0:.0f} s: clear {counts['clear']}, "
          f"unclear {counts['unclear']}, wrong {counts['wrong']}, skipped "
          f"{counts['skipped']}")
    if args.json:
        args.json.write_text(json.dumps(
            [{"class": c.cls, "name": c.name, "command": ["lvdyn", *c.argv], **{
                k: v for k, v in c.result.items() if k != "runner"}} for c in cases],
            indent=1))
    return 0 if counts["wrong"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
