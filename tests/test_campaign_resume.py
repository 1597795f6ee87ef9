"""Resume after ``kill -9`` of ``hmas reproduce`` mid-campaign (a subprocess test, issue 7)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parent
RUNS = 120


def _cmd(out: Path, cfg: Path, *extra: str) -> list[str]:
    return [sys.executable, str(TESTS / "campaign_toys.py"), "reproduce", "toy", "--out",
            str(out), "--config", str(cfg), "--workers", "2", "--no-progress", *extra]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(TESTS) + os.pathsep + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    return env


def _rows(db: Path) -> list[tuple]:
    if not db.is_file():
        return []
    try:
        with sqlite3.connect(db, timeout=10) as con:
            return con.execute(
                "SELECT run_index, status, metrics FROM runs ORDER BY run_index").fetchall()
    except sqlite3.OperationalError:  # table not created yet
        return []


def test_resume_after_sigkill_loses_and_duplicates_nothing(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[toy]\nruns = {RUNS}\nsleep = 0.03\nfigure = false\n")
    out = tmp_path / "run"
    db = out / "toy" / "campaign.db"
    proc = subprocess.Popen(_cmd(out, cfg), env=_env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while len(_rows(db)) < 20 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its pool workers, no clean-up
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    before = _rows(db)
    assert 20 <= len(before) < RUNS, "the kill came too late to test anything"
    assert not (out / "toy" / "results.json").exists()

    res = subprocess.run(_cmd(out, cfg, "--resume"), env=_env(), capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    after = _rows(db)
    assert [r[0] for r in after] == list(range(RUNS))  # none lost, none duplicated
    assert all(r[1] == "ok" for r in after)
    assert {r[0]: r for r in after if r[0] in {b[0] for b in before}} == \
        {b[0]: b for b in before}  # stored runs were kept, not recomputed
    meta = json.loads((out / "toy" / "meta.json").read_text())
    assert meta["campaigns"][0]["computed"] == RUNS - len(before)

    ref_out = tmp_path / "ref"
    ref = subprocess.run(_cmd(ref_out, cfg), env=_env(), capture_output=True, text=True,
                         timeout=120)
    assert ref.returncode == 0, ref.stderr
    assert _rows(ref_out / "toy" / "campaign.db") == after  # metrics identical run by run
    r1 = json.loads((out / "toy" / "results.json").read_text())
    r2 = json.loads((ref_out / "toy" / "results.json").read_text())
    assert r1["mean_x"] == r2["mean_x"] and r1["n_ok"] == r2["n_ok"] == RUNS
