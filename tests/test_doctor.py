"""``hmas doctor``: reports what works, a fix for each failure, exit 0 iff casadi works."""

from __future__ import annotations

import os

import pytest

ca = pytest.importorskip("casadi")

from hmas import doctor  # noqa: E402
from hmas.control.nmpc import acados_backend  # noqa: E402


def test_doctor_reports_working_casadi(tmp_path, capsys):
    rc = doctor.run_doctor(verbose=True, cache_dir=tmp_path)
    out = capsys.readouterr().out
    assert rc == 0
    assert "[ ok ] backend casadi" in out
    assert "[ ok ] backend ipopt" in out
    for plugin in ("ipopt", "hpipm", "qrqp"):
        assert f"plugin '{plugin}' present" in out
    assert "gcc" in out and "make" in out
    assert "backend 'auto' resolves to" in out
    if acados_backend.acados_available()[0]:
        assert "[ ok ] backend acados" in out
    else:
        assert "acados" in out and "fix:" in out


def test_doctor_flags_missing_plugins_with_fix(tmp_path, capsys, monkeypatch):
    # what the slim casadi of comma-deps-acados looks like from inside
    monkeypatch.setattr(ca, "has_conic", lambda name: False)
    monkeypatch.setattr(ca, "has_nlpsol", lambda name: False)
    monkeypatch.setattr(acados_backend, "_status_cache", None)
    try:
        rc = doctor.run_doctor(verbose=False, cache_dir=tmp_path)
    finally:
        acados_backend._status_cache = None
    out = capsys.readouterr().out
    assert rc == 1
    assert "[FAIL] CasADi conic plugin 'hpipm' missing" in out
    assert "fix: pip install --force-reinstall --no-deps casadi" in out
    assert "casadi backend does NOT work" in out


def test_slim_detection_on_this_install():
    # The files of the installed casadi are PyPI's (or no RECORD to tell): never "slim"
    # while its plugins are present.
    assert doctor.slim_casadi_in_place() in (False, None)


def test_doctor_cli(capsys):
    from hmas.cli import main

    assert main(["doctor"]) == 0
    assert "doctor: casadi backend works" in capsys.readouterr().out


def test_repair_command_pins_the_recorded_casadi(monkeypatch):
    """The repair restores the casadi release pip recorded, not whatever is newest."""
    import importlib.metadata as md

    assert doctor.repair_command() == \
        f"pip install --force-reinstall --no-deps casadi=={md.version('casadi')}"

    def missing(name):
        raise md.PackageNotFoundError(name)

    monkeypatch.setattr(doctor.md, "version", missing)
    assert doctor.repair_command() == "pip install --force-reinstall --no-deps casadi"


def test_slim_fix_line_names_the_pinned_repair(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(doctor, "slim_casadi_in_place", lambda: True)
    checks = doctor.run_checks(cache_dir=tmp_path)
    slim = [c for c in checks if c.name == "slim casadi"]
    assert slim and slim[0].ok is False and slim[0].fix == doctor.repair_command()


def test_slim_copy_is_explained_with_one_repair_command(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(doctor, "slim_casadi_in_place", lambda: True)
    doctor.run_doctor(verbose=False, cache_dir=tmp_path)
    out = capsys.readouterr().out
    assert doctor.SLIM_EXPLANATION in out
    assert f"repair: {doctor.repair_command()}" in out


@pytest.mark.skipif(os.environ.get("HMAS_EXPECT_ACADOS") != "1",
                    reason="set HMAS_EXPECT_ACADOS=1 where the install is meant to give acados "
                           "(CI's acados stage: a fresh venv with the README's install)")
def test_one_install_gives_working_acados(tmp_path):
    # the claim of docs/nmpc.md: a fresh `pip install ".[all]"` leaves PyPI casadi's files
    # in place and acados usable, without the repair command
    assert doctor.slim_casadi_in_place() is False
    checks = {c.name: c for c in doctor.run_checks(cache_dir=tmp_path)}
    for name in ("casadi", "plugin ipopt", "plugin hpipm", "acados libraries",
                 "backend casadi", "backend ipopt", "backend acados"):
        assert checks[name].ok is True, (name, checks[name].text)
    assert "one C call per step" in checks["backend acados"].text
    assert "resolves to 'acados'" in checks["auto"].text
