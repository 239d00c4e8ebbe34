"""An unread config key is a warning naming it (``lvdyn validate``; the static check that
every key is read is tests/unit/test_config_usage.py).  Reference: the list of unread keys
in the schema; exact (messages)."""

from __future__ import annotations

from typer.testing import CliRunner

from launcher_cli.cli import app

from ..conftest import CONFIGS


def test_an_unread_key_is_a_warning_naming_it():
    r = CliRunner().invoke(app, ["validate", str(CONFIGS / "launcher.yaml")])
    assert r.exit_code == 0 and "warning" not in r.output      # the shipped config is clean
    r = CliRunner().invoke(app, ["validate", str(CONFIGS / "launcher.yaml"), "--set",
                                 "vehicle.aerodynamics.reference_length_m=3.0"])
    assert r.exit_code == 0
    assert "vehicle.aerodynamics.reference_length_m: no analysis reads this key" in r.output
