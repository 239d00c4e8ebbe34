"""The table of analyses (launcher_cli/registry.py) is the one list: the CLI's commands, the
report's sections and the make rules are exactly its rows; one spelling per analysis; files
of the former spellings (format 2) still read and compare equal to today's.

test: reference, tolerance, why
- test_every_dotted_path_resolves: importlib (each path names a callable), exact.
- test_cli_commands_are_the_registry_rows: the Typer app's own command table, exact (names
  and options are sets of strings).
- test_report_sections_are_the_registry_rows, test_make_rules_are_the_registry_rows: the
  report's and scripts/analyses.py's tables, exact.
- test_one_spelling: the written file, its filetype attribute and its top group against the
  command name, exact (strings).
- test_old_layout_compares_equal_to_the_new: the format-2 writer (write_results with the
  names main wrote: subcommand ``filter_opt`` / ``hopf``, top groups ``/filter_opt``,
  ``/hopf``, ``/sdre_fos``, format_version 2.0) against the format-3 writer on the same
  arrays: compare's defaults (rtol 1e-6, atol 1e-9) on identical numbers, so exit 0; then one
  value changed by 1e-3 relative, 1000 times the tolerance, must exit 4 (the test can fail).
- test_exit_codes_documented: errors.EXIT_CODES against the README's and docs/errors.md's
  tables, exact.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.main import get_command
from typer.testing import CliRunner

from launcher_cli import registry
from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.cli import app
from launcher_cli.errors import EXIT_CODES, RequirementMissed, ResultsDiffer
from launcher_cli.io.h5 import FORMAT_VERSION, write_results
from launcher_cli.io.report import ANALYSES as REPORT_ANALYSES
from launcher_cli.io.report import build_report
from launcher_cli.io.report_sections import READERS

from ..conftest import ROOT

runner = CliRunner()
OTHER_COMMANDS = {"validate", "show", "report", "compare"}


def test_every_dotted_path_resolves():
    for a in registry.ANALYSES:
        for field in ("run", "plot", "report", "check", "campaign", "requirements"):
            path = getattr(a, field)
            if path is not None:
                assert callable(registry.resolve(path)), (a.name, field, path)
    with pytest.raises(ValueError):
        registry.resolve("launcher_cli.registry")


def test_cli_commands_are_the_registry_rows():
    group = get_command(app)
    assert set(group.commands) == set(registry.command_names()) | OTHER_COMMANDS
    for a in registry.ANALYSES:
        for name in (a.name, *a.aliases):
            opts = {o for p in group.commands[name].params for o in p.opts}
            assert ("--trajectory" in opts) == a.trajectory, name
            assert ("--monte-carlo" in opts) == (a.campaign is not None), name
            assert ("--fail-on-violation" in opts) == (a.requirements is not None), name
            assert registry.by_name(name) is a


def test_report_sections_are_the_registry_rows():
    assert REPORT_ANALYSES == [(a.name, a.title, a.results_file) for a in registry.ANALYSES]
    assert set(READERS) == {a.name for a in registry.ANALYSES}
    for a in registry.ANALYSES:
        assert registry.resolve(a.report) is READERS[a.name]


def test_make_rules_are_the_registry_rows():
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import analyses as rules  # scripts/analyses.py
    finally:
        sys.path.pop(0)
    assert [r[0] for r in rules.RULES] == [a.name for a in registry.ANALYSES]
    assert rules.FROM_TRAJECTORY == {a.name for a in registry.ANALYSES if a.trajectory}
    names = {a.name for a in registry.ANALYSES}
    assert set(rules.FIRST) | set(rules.AFTER) | set(rules.AFTER.values()) | \
        set(rules.ONE_AT_A_TIME) | set(rules.REPORT_SETS) <= names
    planned = rules.plan(sorted((ROOT / "configs").glob("*.yaml")))
    assert {p[0] for p in planned} == names                 # the shipped configs run all
    for sub, fname, _, _ in planned:
        assert fname == registry.by_name(sub).results_file


def _result(name: str, group: str) -> AnalysisResult:
    """The same arrays under a given subcommand and top group: a coordinate with a
    dimension scale, a 2-D dataset on it, strings and a group attribute."""
    res = AnalysisResult(name)
    t = np.linspace(0.0, 1.0, 5)
    res.add(f"{group}/sub/time", t, "s", "time")
    res.add(f"{group}/sub/value", np.outer(t, [1.0, 2.0]), "1",
            f"value (its time in {group}/sub/time)", dims=(f"{group}/sub/time", None))
    res.add(f"{group}/names", ["a", "b"], "1", "names")
    res.attributes[group] = {"note": "same"}
    return res


#: (command, its format-2 subcommand and results file stem, its format-2 top group)
OLD = [("filter-opt", "filter_opt", "/filter_opt"), ("hopf-locus", "hopf", "/hopf"),
       ("sdre-fos-sim", "sdre-fos-sim", "/sdre_fos")]


def _write_old_and_new(tmp_path: Path) -> tuple[Path, Path]:
    old, new = tmp_path / "old" / "cfg", tmp_path / "new" / "cfg"
    for name, old_sub, old_group in OLD:
        p = write_results(_result(old_sub, old_group), old, "a: 1\n", f"lvdyn {name} c.yaml")
        with h5py.File(p, "r+") as f:
            f.attrs["format_version"] = "2.0"
        write_results(_result(name, f"/{name}"), new, "a: 1\n", f"lvdyn {name} c.yaml")
    return old.parent, new.parent


def test_one_spelling(tmp_path):
    _, new = _write_old_and_new(tmp_path)
    assert FORMAT_VERSION.split(".")[0] == "3"
    for name, _, _ in OLD:
        a = registry.by_name(name)
        with h5py.File(new / "cfg" / a.results_file) as f:
            assert f.attrs["filetype"] == a.filetype == f"lvdyn/{name}"
            assert set(f) == {name, "provenance"} and a.group == f"/{name}"


def test_old_layout_compares_equal_to_the_new(tmp_path):
    old, new = _write_old_and_new(tmp_path)
    assert sorted(p.name for p in (old / "cfg").glob("*.h5")) == [
        "filter_opt.h5", "hopf.h5", "sdre-fos-sim.h5"]
    r = runner.invoke(app, ["compare", str(old), str(new), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["files"] == ["cfg/filter-opt.h5", "cfg/hopf-locus.h5", "cfg/sdre-fos-sim.h5"]
    assert d["only_in_a"] == d["only_in_b"] == [] and d["n_datasets_compared"] == 3 * 4
    # the dimension scales survive the translation (compared by name)
    r = runner.invoke(app, ["show", str(old / "cfg" / "filter_opt.h5")])
    assert r.exit_code == 0 and "/filter-opt/sub/value  (5, 2) (time, -)" in r.output
    # the report files them under today's sections, read without error
    _, summ = build_report(old)
    kinds = {v["analysis"] for v in summ["results"].values()}
    assert kinds == {"filter-opt", "hopf-locus", "sdre-fos-sim"}
    # a change in the old file is found under its new name
    with h5py.File(old / "cfg" / "hopf.h5", "r+") as f:
        f["/hopf/sub/value"][2, 1] *= 1.0 + 1e-3
    r = runner.invoke(app, ["compare", str(old), str(new), "--json"])
    assert r.exit_code == ResultsDiffer.exit_code == 4
    (c,) = json.loads(r.output)["changes"]
    assert (c["file"], c["name"], c["index"]) == ("cfg/hopf-locus.h5", "/hopf-locus/sub/value",
                                                  [2, 1])


def test_exit_codes_documented():
    assert RequirementMissed.exit_code == 3 and ResultsDiffer.exit_code == 4
    for doc in (ROOT / "README.md", ROOT / "docs" / "errors.md"):
        rows = {int(m) for m in re.findall(r"^\| (\d+) \|", doc.read_text(), re.M)}
        assert set(EXIT_CODES) <= rows, (doc, set(EXIT_CODES) - rows)
