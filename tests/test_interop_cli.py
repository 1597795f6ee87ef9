"""The interop command groups exist, and `hmas` does not need the interop extra to start."""

import subprocess
import sys

from hmas.cli import build_parser


def test_mavlink_and_media_commands_are_registered():
    p = build_parser()
    a = p.parse_args(["mavlink", "land", "--connection", "udpin:127.0.0.1:14540", "--arm"])
    assert a.arm and a.rate > 33
    a = p.parse_args(["mavlink", "sim", "--connection", "udpout:127.0.0.1:14540"])
    assert a.path == "straight"
    a = p.parse_args(["media", "somewhere"])
    assert a.dir == "somewhere"


def test_importing_the_cli_does_not_import_the_optional_packages():
    code = ("import sys, hmas.cli; hmas.cli.build_parser(); import hmas.interop.mavlink, "
            "hmas.interop.mcap_log, hmas.interop.rotorpy_adapter, hmas.interop.animate; "
            "print(sorted(m for m in ('pymavlink', 'mcap', 'rotorpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
