#!/usr/bin/env bash
# Run every available analysis over every shipped config; stop at the first failure.
# Usage: scripts/run_all.sh [RESULTS_DIR]   (lvdyn must be on PATH, e.g. .venv/bin)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-results}
run() {  # run SUBCOMMAND CONFIG
  local sub=$1 cfg=$2 stem
  stem=$(basename "$cfg" .yaml)
  echo "== lvdyn $sub $cfg"
  lvdyn "$sub" "$cfg" --out "$out/$stem" --quiet || { echo "FAILED: lvdyn $sub $cfg" >&2; exit 1; }
}
for cfg in configs/*.yaml; do
  if grep -q "^vehicle:" "$cfg"; then run modes "$cfg"; fi
  if grep -q "^mission:" "$cfg"; then run trajectory "$cfg"; fi
  if grep -q '^  hopf:' "$cfg"; then run hopf "$cfg"; fi
  if grep -q "^  sdre_fos:" "$cfg"; then run sdre-fos-sim "$cfg"; fi
done
echo "all analyses passed; results in $out/"
