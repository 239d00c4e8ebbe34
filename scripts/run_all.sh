#!/usr/bin/env bash
# Run every available analysis over every shipped config; stop at the first failure and exit
# with its code (1 numerical failure, 2 bad config; 3 a missed requirement when
# --fail-on-violation is given, which goes to every analysis that takes it).
# Which analyses a config gets: scripts/analyses.py, from the table of analyses
# (launcher_cli/registry.py; the one `make report` uses too).
# Usage: scripts/run_all.sh [--fail-on-violation] [RESULTS_DIR]
#        (lvdyn and the python it runs on must be on PATH, e.g. PATH=.venv/bin:$PATH)
set -euo pipefail
cd "$(dirname "$0")/.."
fail_on_violation=0
if [[ ${1:-} == --fail-on-violation ]]; then fail_on_violation=1; shift; fi
out=${1:-results}
plan=$(python3 scripts/analyses.py list configs/*.yaml) || {
  echo "FAILED: scripts/analyses.py (is the lvdyn venv's bin first on PATH?)" >&2; exit 2; }
while read -r sub cfg from; do
  [[ -n $sub ]] || continue
  stem=$(basename "$cfg" .yaml)
  flags=(--out "$out/$stem" --quiet)
  # margins, filter-opt and the launcher's SDRE take their flight points from this run's trajectory
  if [[ ${from:-} == trajectory ]]; then flags+=(--trajectory "$out/$stem/trajectory.h5"); fi
  if ((fail_on_violation)) && [[ $(lvdyn "$sub" --help </dev/null) == *--fail-on-violation* ]]
  then
    flags+=(--fail-on-violation)
  fi
  echo "== lvdyn $sub $cfg ${flags[*]}"
  rc=0
  lvdyn "$sub" "$cfg" "${flags[@]}" </dev/null || rc=$?
  if ((rc)); then echo "FAILED (exit $rc): lvdyn $sub $cfg" >&2; exit "$rc"; fi
done <<< "$plan"
echo "all analyses passed; results in $out/"
