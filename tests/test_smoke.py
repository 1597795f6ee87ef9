"""Smoke tests of the package skeleton and the CLI error contract."""

import subprocess
import sys

import hmas
from hmas.cli import main


def test_version_matches_package():
    assert hmas.__version__ == "0.1.0"


def test_cli_unknown_file_is_one_line_exit_2(capsys):
    code = main(["rigidity", "no_such_file.toml"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "file not found" in err


def test_python_m_hmas_help():
    out = subprocess.run([sys.executable, "-m", "hmas", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "reproduce" in out.stdout
