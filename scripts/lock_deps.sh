#!/usr/bin/env bash
# Refresh constraints.txt: the exact versions (transitive included) of every package the
# venv of `make test`, `make report`, `make bench` and `make docs` installs, resolved anew
# from pyproject.toml's open ranges in a scratch venv.  `make upgrade-deps` runs this, then
# rebuilds .venv from the new file and runs the tests: commit the file only if they pass.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-python3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$PY" -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install --quiet --upgrade pip setuptools
"$tmp/venv/bin/pip" install --quiet -e '.[test,docs]'
{
  echo "# Exact versions that 'make test' passed with; every make target that builds .venv"
  echo "# installs with '-c constraints.txt'.  Regenerate with 'make upgrade-deps' (never by hand)."
  echo "# Resolved $(date -u +%Y-%m-%d) on $("$tmp/venv/bin/python" -c 'import platform; print(platform.python_version(), platform.machine())')."
  "$tmp/venv/bin/pip" freeze --all --exclude-editable | grep -v -E '^(-e |lvdyn==)' | LC_ALL=C sort -f
} > "$tmp/constraints.txt"
mv "$tmp/constraints.txt" constraints.txt
echo "constraints.txt: $(grep -c '==' constraints.txt) pinned packages"
