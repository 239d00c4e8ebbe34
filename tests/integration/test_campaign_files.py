"""Who writes a partial campaign (issue 25, class 7): a campaign that a live process is
writing is never offered for deletion or resumption; a refused --resume gives advice that
works.

Test: reference, tolerance, why

- test_a_live_writer_is_named_and_a_dead_one_is_resumed: a real child process stands for the
  live writer (its pid in the chunk directory's OWNER file); exact messages and exit paths.
- test_the_advice_after_a_refused_resume_works: the advice followed literally (the two paths
  it names deleted) lets a fresh run start; exact.
- test_a_writer_whose_partial_file_is_not_there_yet_is_named: a live child process in the
  OWNER file of a chunk directory with no partial file beside it (a run starting, or
  finishing: the partial file is removed before its chunks); --resume and a plain run are
  both refused naming its pid, and the chunk directory is left alone; once the writer is
  gone and its finished file is there, --resume names that file; exact messages.
"""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from launcher_cli.analyses import margins as M
from launcher_cli.config import load_config
from launcher_cli.errors import ConfigError
from launcher_cli.io.campaign_h5 import OWNER, campaign_paths, campaign_store, chunk_dir
from launcher_cli.model import campaign as C

from ..conftest import CONFIGS

TABLE = ("analyses.margins.flight_points={time_s: [72.0], velocity_m_s: [938.0], "
         "dynamic_pressure_Pa: [45000.0], mach: [2.9]}")
CHEAP = [TABLE, "analyses.margins.times_s=null", "analyses.margins.discrete=false",
         "analyses.margins.n_modes=1"]


class _Stop(KeyboardInterrupt):
    pass


def _interrupted(tmp_path, n=3, seed=1):
    """A partial margins campaign left by an interrupted run (one sample done)."""
    loaded = load_config(CONFIGS / "launcher.yaml", CHEAP)
    plan = M.campaign_plan(loaded, n, seed)
    yaml = loaded.resolved_yaml()

    def stop(done, total, what):
        if done >= 1:
            raise _Stop()

    with pytest.raises(_Stop):
        C.run_campaign(plan, campaign_store(tmp_path, plan, yaml, "x"), workers=1, chunk=1,
                       progress=stop)
    return plan, yaml, campaign_paths(tmp_path, "margins")[1]


def test_a_live_writer_is_named_and_a_dead_one_is_resumed(tmp_path):
    plan, yaml, partial = _interrupted(tmp_path)
    import os

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (chunk_dir(partial) / OWNER).write_text(f"{os.uname().nodename} {child.pid}\n")
        with pytest.raises(ConfigError, match=f"process {child.pid} is still running"):
            C.run_campaign(plan, campaign_store(tmp_path, plan, yaml, "x", resume=True),
                           workers=1)
        with pytest.raises(ConfigError, match=f"process {child.pid} is running a campaign"):
            C.run_campaign(plan, campaign_store(tmp_path, plan, yaml, "x"), workers=1)
    finally:
        child.kill()
        child.wait()
    out = C.run_campaign(plan, campaign_store(tmp_path, plan, yaml, "x", resume=True),
                         workers=1)
    assert out.path.exists() and not partial.exists() and not chunk_dir(partial).exists()


def test_the_advice_after_a_refused_resume_works(tmp_path):
    plan, yaml, partial = _interrupted(tmp_path)
    other = M.campaign_plan(load_config(CONFIGS / "launcher.yaml", CHEAP), 3, 2)  # seed 2
    with pytest.raises(ConfigError) as e:
        C.run_campaign(other, campaign_store(tmp_path, other, yaml, "x", resume=True),
                       workers=1)
    msg = str(e.value)
    assert "different campaign" in msg and "run without --resume" not in msg
    assert f"delete {partial} and {chunk_dir(partial)}" in msg
    partial.unlink()
    shutil.rmtree(chunk_dir(partial))
    out = C.run_campaign(other, campaign_store(tmp_path, other, yaml, "x"), workers=1)
    assert out.path.exists()


def test_a_writer_whose_partial_file_is_not_there_yet_is_named(tmp_path):
    import os
    from types import SimpleNamespace

    plan = SimpleNamespace(subcommand="margins", n=2, quantities={})   # only opened
    partial = campaign_paths(tmp_path, "margins")[1]
    chunks = chunk_dir(partial)
    chunks.mkdir()
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (chunks / OWNER).write_text(f"{os.uname().nodename} {child.pid}\n")
        with pytest.raises(ConfigError, match=f"process {child.pid} is still running"):
            campaign_store(tmp_path, plan, "", "x", resume=True)()
        with pytest.raises(ConfigError, match=f"process {child.pid} is running a campaign"):
            campaign_store(tmp_path, plan, "", "x")()
    finally:
        child.kill()
        child.wait()
    assert (chunks / OWNER).exists() and not partial.exists()
    campaign_paths(tmp_path, "margins")[0].write_bytes(b"")   # the writer finished since
    with pytest.raises(ConfigError, match="margins_campaign.h5 is finished"):
        campaign_store(tmp_path, plan, "", "x", resume=True)()


def test_ctrl_c_of_a_two_worker_campaign_is_one_line(tmp_path):
    """Issue 25 class 7: Ctrl-C at the terminal reaches the whole process group (the CLI and
    its Dask workers, simulated by SIGINT to the group); the CLI answers it alone: exit 130,
    one line, no worker traceback, the samples done kept for --resume."""
    import os
    import signal
    import time

    out = tmp_path / "out"

    def child_setup():
        os.setsid()                                   # its own process group, as a terminal's
        signal.signal(signal.SIGINT, signal.SIG_DFL)  # a background shell may ignore it

    p = subprocess.Popen(
        [sys.executable, "-m", "launcher_cli", "margins", str(CONFIGS / "launcher.yaml"),
         *[a for s in CHEAP for a in ("--set", s)], "--monte-carlo", "40", "--workers", "2",
         "--chunk", "1", "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=child_setup)
    chunks = chunk_dir(campaign_paths(out, "margins")[1])
    deadline = time.monotonic() + 180                 # a hang guard, not a timing assertion
    while not (chunks.is_dir() and any(chunks.glob("chunk-*.npz"))):
        assert p.poll() is None and time.monotonic() < deadline, p.stderr.read()
        time.sleep(0.1)
    os.killpg(p.pid, signal.SIGINT)
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    assert "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines() == [
        f"interrupted: the samples done are kept in {campaign_paths(out, 'margins')[1]}; "
        "--resume continues"], stderr
