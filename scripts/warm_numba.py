"""Compile lvdyn's numba kernels into their on-disk cache before the test suite runs.

numba compiles a kernel on its first call and keeps the machine code beside the source
(``__pycache__``, ``cache=True``); every later process loads it in milliseconds.  From a
fresh clone the cache is empty, and the two pytest workers (and the CLI runs they start)
would each compile the same kernels at the same time, about a minute of CPU.  ``make test``
runs this script's groups beside the linters instead, once each: every compiled path runs
one small case through the CLI, as a user would run it.

    python scripts/warm_numba.py flight     # the rigid and the flexible ascent
    python scripts/warm_numba.py loops      # margins, sdre-fos-sim, modes

Nothing is written outside a temporary directory, which is removed.  A run that fails is
a failed build (it is the CLI failing on a shipped config).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

#: group -> (command, config, --set overrides) run in that order
GROUPS: dict[str, list[tuple[str, str, list[str]]]] = {
    "flight": [
        ("trajectory", "launcher.yaml", ["analyses.trajectory.rtol=1e-6",
                                         "analyses.trajectory.output_interval_s=5.0"]),
        ("trajectory", "launcher.yaml", ["analyses.trajectory.model=flexible",
                                         "analyses.trajectory.output_interval_s=5.0"]),
    ],
    "loops": [
        ("sdre-fos-sim", "sdre_benchmark.yaml", ["analyses.sdre_fos.duration_s=3.0"]),
        ("margins", "launcher.yaml", ["analyses.margins.times_s=[51.0]"]),
        ("modes", "avum.yaml", ["analyses.modes.element_length_m=0.5"]),
    ],
}


def main(names: list[str]) -> int:
    from typer.testing import CliRunner

    from launcher_cli.cli import app

    runner = CliRunner()
    with tempfile.TemporaryDirectory(prefix="lvdyn-warm-") as tmp:
        for name in names or list(GROUPS):
            for k, (command, config, sets) in enumerate(GROUPS[name]):
                args = [command, str(CONFIGS / config), "--no-plots", "--quiet", "--out",
                        str(Path(tmp) / f"{name}-{k}")]
                for s in sets:
                    args += ["--set", s]
                t0 = time.perf_counter()
                r = runner.invoke(app, args)
                if r.exit_code != 0:
                    print(f"warm_numba: {' '.join(args[:2])} failed (exit {r.exit_code}):\n"
                          f"{r.output}", file=sys.stderr)
                    return 1
                print(f"warm_numba: {command} {config}: {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
