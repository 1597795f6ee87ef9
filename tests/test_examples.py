"""Every script in ``examples/`` runs headless and succeeds (DESIGN.md habit 8).

Each example is started as a subprocess with this interpreter, ``MPLBACKEND=Agg`` and a
temporary ``--out`` folder. A non-zero exit code FAILS the test (it is not skipped); the only
skip is an example that needs an optional extra (CasADi for the NMPC examples) when that extra
is not installed. Besides the exit code, each test checks that the example printed what it
computed and wrote its figure / store, so an example that silently does nothing also fails.
The examples are small on purpose: all six take about 15-20 s together on a 2-core machine.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TIMEOUT_S = 180  # generous: the slowest example takes ~6 s alone, more on a loaded machine

# name -> (optional module it needs, file it must write, strings its output must contain)
CASES = {
    "rigidity_analysis": (None, "rigidity_analysis.png",
                          ["FLEXIBLE", "flexible motion 1", "RIGID", "after adding edge"]),
    "formation_sa_vs_ma": (None, "formation_sa_vs_ma.png", ["SA: t_s", "MA: t_s"]),
    "localize_target": (None, "localize_target.png", ["estimate p_t", "covariance", "J ="]),
    "tilting_nmpc": ("casadi", "tilting_nmpc.png", ["mean position error", "mean attitude"]),
    "landing_controller": ("casadi", "landing_controller.png", ["-> tracking", "landed at"]),
    "custom_campaign": (None, "custom_campaign.db",
                        ["40 runs, 20 computed", "identical after resume: True"]),
}


def test_every_example_is_covered():
    """A new script in examples/ must be added to CASES (so CI runs it)."""
    scripts = {p.stem for p in EXAMPLES.glob("*.py")}
    assert scripts == set(CASES), f"examples without a test or tests without an example: " \
        f"{sorted(scripts ^ set(CASES))}"


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs(name: str, tmp_path: Path):
    extra, artefact, expected = CASES[name]
    if extra is not None and importlib.util.find_spec(extra) is None:
        pytest.skip(f"{name} needs the optional dependency {extra!r} (pip install 'hmas[nmpc]')")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / f"{name}.py"), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=TIMEOUT_S, env=env, cwd=tmp_path,
    )
    assert proc.returncode == 0, (
        f"examples/{name}.py exited with {proc.returncode}\n--- stdout\n{proc.stdout}\n"
        f"--- stderr\n{proc.stderr}")
    for s in expected:
        assert s in proc.stdout, f"examples/{name}.py did not print {s!r}:\n{proc.stdout}"
    out = tmp_path / artefact
    assert out.is_file() and out.stat().st_size > 0, f"examples/{name}.py did not write {out}"
