"""Which analyses each config gets, and the files it is read from: one table for
``scripts/run_all.sh`` (``list``) and the Makefile's per-results-file rules (``make``).

    python scripts/analyses.py list CONFIG...          # "SUBCOMMAND CONFIG" per line
    python scripts/analyses.py make RESULTS CONFIG...  # Make rules, one per results file
    python scripts/analyses.py time LABEL COMMAND...   # run it, then "[time] LABEL: 4.2 s ..."

A config gets an analysis when its top-level file has the key of the analysis' row of the
table of analyses (``launcher_cli.registry``, ``runs_when``: a vehicle gets its modes, a
mission its trajectory, ``analyses.hopf`` the Hopf locus ...), and only if this lvdyn has
the command; ``RULES`` is that table, read here. A results file's
prerequisites are the config, every file it includes (read by the config loader, so
nested includes count) and the package's analysis sources (``$(ANALYSIS_SRC)``).

The rules are safe for ``make -j``: every analysis writes its own files (through a private
stage), the ones that read a trajectory run after it, and two orders save work (order only,
no rerun follows from them): ``filter-opt`` runs after the same config's ``margins`` (it
then finds the margin reports of the loops ``margins`` evaluated in ``$LVDYN_MARGINS_CACHE``
instead of evaluating them again), and one ``sdre-fos-sim`` after the other (the first
compiles the SDRE kernel into numba's cache, the next loads it).  Each rule prints how long
its analysis took (``time``).  ``REPORT_SETS``: the overrides make report gives an analysis
(filter-opt's design run warm-started from its result); ``list`` (the batch script) runs the
configs as written.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
import time
from pathlib import Path

from launcher_cli.registry import ANALYSES

# (subcommand, results file, key path in the top-level config file), one per analysis
RULES = [(a.name, a.results_file, a.runs_when) for a in ANALYSES]
#: analyses that take --trajectory RESULTS/<stem>/trajectory.h5 after the trajectory run
#: (their flight points from the same ascent instead of flying it again)
FROM_TRAJECTORY = {a.name for a in ANALYSES if a.trajectory}
#: analysis -> the analysis of the same config it runs after, when both are to run (order
#: only: the first one's results are not an input)
AFTER = {"filter-opt": "margins"}
#: what make report sets on an analysis' command line (``--set``; the rest of the config as
#: written).  filter-opt: the design run of ``analyses.filter_opt`` (``lvdyn filter-opt`` and
#: the benchmark run it as written, ten minutes on the shipped launcher) warm-started from
#: its result, the vehicle's filters, with no generation, no polish and no Pareto sweep
#: (each point a polish): the run returns its start bit for bit (filters.yaml equals the
#: vehicle's filters) after evaluating it on every design case, the check cases and every
#: margins slice-case, the numbers of the report's filter-opt section.
REPORT_SETS = {"filter-opt": ["analyses.filter_opt.initial=null", "analyses.filter_opt.maxiter=0",
                              "analyses.filter_opt.polish_maxiter=0",
                              "analyses.filter_opt.pareto_weights=[]"]}
#: analyses that run one config after another (order only): the first compiles the numba
#: kernels (the SDRE update) into the cache, the others load them instead of compiling them
#: at the same time; the ones that wait for no trajectory come first
ONE_AT_A_TIME = {"sdre-fos-sim"}
#: the order ``make -j`` starts them in (the others after, in plan order): the trajectory
#: first (margins, filter-opt and the launcher's SDRE wait for it), then the longest that
#: wait for nothing
FIRST = ("trajectory", "hopf-locus", "sdre-fos-sim")


def _commands() -> set[str]:
    from typer.main import get_command

    from launcher_cli.cli import app

    return set(get_command(app).commands)      # type: ignore[attr-defined]


def _raw_keys(cfg: Path) -> dict:
    import yaml

    data = yaml.safe_load(cfg.read_text())
    return data if isinstance(data, dict) else {}


def plan(configs: list[Path]) -> list[tuple[str, str, Path, list[Path]]]:
    """(subcommand, results file, config, [config and its includes]) per analysis to run."""
    from launcher_cli.config.loader import load_yaml_tree

    have = _commands()
    out = []
    for cfg in configs:
        raw = _raw_keys(cfg)
        _, locs = load_yaml_tree(cfg)
        files = sorted({Path(f) for f, _ in locs.values()} - {cfg})
        for sub, fname, keys in RULES:
            node = raw
            for k in keys:
                node = node.get(k) if isinstance(node, dict) else None
            if node is not None and sub in have:
                out.append((sub, fname, cfg, [cfg, *files]))
    return out


def takes_trajectory(sub: str, cfg: Path, planned: list[tuple[str, str, Path, list[Path]]]
                     ) -> bool:
    """margins and sdre-fos-sim read their flight points from the same run's trajectory.h5
    (--trajectory) instead of flying the ascent again, when that config gets a trajectory."""
    return sub in FROM_TRAJECTORY and any(p[0] == "trajectory" and p[2] == cfg
                                          for p in planned)


def timed(label: str, command: list[str]) -> int:
    """Run ``command``; print ``[time] LABEL: 12.3 s (CPU 11.9 s)`` (wall time, and the
    processor time it used, which a machine shared with other work leaves comparable) and
    return its exit code."""
    import resource

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime

    t0, c0 = time.perf_counter(), cpu()
    child = subprocess.Popen(command)
    while True:
        try:
            rc = child.wait()
            break
        except KeyboardInterrupt:      # the command had the Ctrl-C too: wait for its cleanup
            continue
    print(f"[time] {label}: {time.perf_counter() - t0:.1f} s (CPU {cpu() - c0:.1f} s)"
          + ("" if rc == 0 else f" (exit {rc})"), flush=True)
    return rc


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] not in ("list", "make", "time") or (
            argv[0] in ("make", "time") and len(argv) < 3):
        print(__doc__, file=sys.stderr)
        return 2
    if argv[0] == "time":
        return timed(argv[1], argv[2:])
    if argv[0] == "list":
        planned = plan([Path(c) for c in argv[1:]])
        for sub, _, cfg, _ in planned:
            print(sub, cfg, "trajectory" if takes_trajectory(sub, cfg, planned) else "")
        return 0
    results = argv[1]
    targets = []
    print("# generated by scripts/analyses.py: one rule per results file")
    planned = plan([Path(c) for c in argv[2:]])
    before: dict[int, str] = {}             # plan index -> the target it runs after
    for sub in ONE_AT_A_TIME:
        chain = sorted((i for i, p in enumerate(planned) if p[0] == sub),
                       key=lambda i: takes_trajectory(sub, planned[i][2], planned))
        for a, b in zip(chain, chain[1:], strict=False):
            before[b] = f"{results}/{planned[a][2].stem}/{planned[a][1]}"
    for i, (sub, fname, cfg, deps) in enumerate(planned):
        out_dir = f"{results}/{cfg.stem}"
        target = f"{out_dir}/{fname}"
        targets.append(target)
        extra, more = "", ""
        if takes_trajectory(sub, cfg, planned):
            extra = f" {out_dir}/trajectory.h5"
            more = f" --trajectory {shlex.quote(out_dir + '/trajectory.h5')}"
        order = "".join(f" {out_dir}/{p[1]}" for p in planned
                        if p[2] == cfg and p[0] == AFTER.get(sub))
        order += f" {before[i]}" if i in before else ""
        label = shlex.quote(f"{sub} {cfg}")
        # the overrides below are an input too: a changed REPORT_SETS reruns the analysis
        sets_src = " scripts/analyses.py" if sub in REPORT_SETS else ""
        print(f"{target}: {' '.join(str(d) for d in deps)}{extra}{sets_src} $(ANALYSIS_SRC) | "
              f"$(STAMP){order}")
        more += "".join(f" --set {shlex.quote(x)}" for x in REPORT_SETS.get(sub, []))
        print(f"\t$(TIMED) {label} $(LVDYN) {sub} {shlex.quote(str(cfg))} --out "
              f"{shlex.quote(out_dir)}{more} --quiet $(LVDYN_FLAGS)")
    first = {t: FIRST.index(p[0]) for t, p in zip(targets, planned, strict=True)
             if p[0] in FIRST}
    targets.sort(key=lambda t: first.get(t, len(FIRST)))       # stable: plan order after
    print(f"ANALYSIS_H5 := {' '.join(targets)}")
    return 0


if __name__ == "__main__":
    from launcher_cli.errors import LvdynError

    try:
        raise SystemExit(main(sys.argv[1:]))
    except LvdynError as exc:               # a broken config: its file and line, no traceback
        print(f"config error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
