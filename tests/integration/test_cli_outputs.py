"""What a run leaves on disk: nothing partial, nothing it was not asked to write.

Every CLI case runs the CLI in a fresh interpreter (``python -c ... main()``, the
``lvdyn`` helper of tests/conftest.py) and checks the exit code, the one-line message and
what is left on disk.  The reference of each test is the contract in docs/errors.md (exit
codes, "one line naming the path/key", "nothing partial"); no numeric tolerance is involved
(exit codes, messages and directory listings are exact).

- interrupts and signals: SIGINT while plotting is exit 130, SIGTERM during the analysis is
  143, and the output directory is left as it was; concurrent runs into one directory each
  write a whole file; the plot writer's temporary names are unique.
- the output directory is checked before any work: an ``--out`` that is a file, lies under a
  file or is not writable is exit 2 before the analysis runs.
- the umask is honoured by the results file's mode.
- special output files: a FIFO, a character device (``os.mknod``), a symbolic link and a
  directory given as ``report --out/--summary`` or lying where a run (or a campaign) writes
  its results are refused with exit 2, and are left as they were (``os.lstat`` mode
  unchanged).
- a full disk: a 12 KiB tmpfs (``mount -t tmpfs``, root only: skipped with the reason
  otherwise) holds no modes results file: exit 1, one line naming ``OUT/modes.h5`` and "No
  space left on device", the output directory left empty; an ENOSPC from the plotting
  library (patched in) the same way; any other OSError stays an internal error.
- a SIGKILLed run's stage is removed by the next run once old (``os.utime``), a young one
  and a live process's are kept; a rerun removes its own stale plots and nothing else;
  SIGTERM while planning a campaign is "terminated" (143).
"""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ..conftest import AVUM, FAST_MODES, LAUNCHER, listing, lvdyn, one_line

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


# --- 7. the umask is honoured ----------------------------------------------------------------

@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o002, 0o664)])
def test_results_file_mode_follows_the_umask(tmp_path, umask, mode):
    out = tmp_path / "o"
    r = lvdyn("modes", AVUM, "--out", str(out), *FAST_MODES, umask=umask)
    assert r.returncode == 0, r.stderr
    for name in ("modes.h5", "modes_shapes.png", "modes_frequency.png"):
        assert stat.S_IMODE((out / name).stat().st_mode) == mode, name


ROOT_ONLY = pytest.mark.skipif(os.geteuid() != 0, reason="device nodes and mounts need root")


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
