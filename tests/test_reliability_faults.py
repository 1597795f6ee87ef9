"""Fault injection (issue 15): dead workers, kill -9, disk full, corrupted stores, read-only
outputs, closed pipes. Every fault ends in complete results (after ``--resume`` where the
process itself died) or one line on stderr and exit code 2, never a traceback.

The outcomes here are listed in ``docs/reliability.md``. ``kill -9`` of ``hmas reproduce``
followed by ``--resume`` (equal to an uninterrupted run, row for row) is
``tests/test_campaign_resume.py``.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import sqlite3
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from hmas.campaign import (
    CampaignOptions,
    ResultStore,
    run_campaign,
    run_rng,
    shared_executor,
)
from hmas.campaign.runner import WORKER_RETRIES
from hmas.errors import BackendUnavailableError

TESTS = Path(__file__).resolve().parent


# ----------------------------------------------------------------------------- toy runs
# module level, so that forked workers find them by reference


def toy_kill_once(config: dict, i: int, seed: int) -> dict:
    """Run ``config["victim"]`` SIGKILLs its own worker the first time it runs."""
    marker = Path(config["marker"])
    if i == config["victim"] and not marker.exists():
        marker.write_text("died once")
        os.kill(os.getpid(), signal.SIGKILL)
    return {"i": i, "x": float(run_rng(seed).normal())}


def toy_kill_always(config: dict, i: int, seed: int) -> dict:
    """Run ``config["victim"]`` SIGKILLs its worker every time (and counts its attempts)."""
    if i == config["victim"]:
        with open(config["marker"], "a") as fh:
            fh.write("x")
        os.kill(os.getpid(), signal.SIGKILL)
    return {"i": i, "x": float(run_rng(seed).normal())}


def _reference(tmp_path: Path, runs: int) -> list:
    ref = run_campaign("r", toy_kill_once, {"victim": -1, "marker": str(tmp_path / "none")},
                       runs, 7, tmp_path / "ref.db", CampaignOptions(backend="serial",
                                                                     progress=False))
    return ref.metrics


# ----------------------------------------------------------------------------- dead worker


@pytest.mark.parametrize("shared", [False, True], ids=["own-pool", "shared_executor"])
def test_a_worker_killed_once_is_replaced_and_its_runs_retried(tmp_path, shared):
    runs = 12
    cfg = {"victim": 3, "marker": str(tmp_path / "marker"), }
    # the reference must not share the victim's config (the hash would differ anyway)
    opts = CampaignOptions(workers=2, progress=False)
    if shared:
        with shared_executor(opts):
            res = run_campaign("k", toy_kill_once, cfg, runs, 7, tmp_path / "c.db", opts)
            again = run_campaign("k2", toy_kill_once, cfg, runs, 7, tmp_path / "c.db", opts)
        assert again.n_failed == 0  # the rebuilt shared pool serves the next campaign
    else:
        res = run_campaign("k", toy_kill_once, cfg, runs, 7, tmp_path / "c.db", opts)
    assert (tmp_path / "marker").exists()  # the worker really died
    assert res.n_failed == 0 and res.n_ok == runs
    ref = _reference(tmp_path, runs)
    assert [m["x"] for m in res.metrics] == [m["x"] for m in ref]  # row for row


def test_a_run_that_always_kills_its_worker_is_recorded_failed_after_bounded_retries(tmp_path):
    cfg = {"victim": 2, "marker": str(tmp_path / "attempts")}
    res = run_campaign("a", toy_kill_always, cfg, 8, 7, tmp_path / "c.db",
                       CampaignOptions(workers=2, progress=False))
    assert set(res.errors) == {2} and "worker process died" in res.errors[2]
    assert res.n_ok == 7
    attempts = len((tmp_path / "attempts").read_text())
    assert 1 + WORKER_RETRIES <= attempts <= 2 + WORKER_RETRIES


def test_a_callers_executor_that_breaks_raises_a_typed_error_naming_shared_executor(tmp_path):
    cfg = {"victim": 0, "marker": str(tmp_path / "marker")}
    with ProcessPoolExecutor(max_workers=1) as ex:
        with pytest.raises(BackendUnavailableError, match="shared_executor"):
            run_campaign("e", toy_kill_once, cfg, 4, 7, tmp_path / "c.db",
                         CampaignOptions(workers=1, progress=False), executor=ex)
    # a resume without executor= completes the campaign
    res = run_campaign("e", toy_kill_once, cfg, 4, 7, tmp_path / "c.db",
                       CampaignOptions(workers=1, progress=False, resume=True))
    assert res.n_ok == 4


# ----------------------------------------------------------------------------- helpers

import numpy as np  # noqa: E402

import campaign_toys as toys  # noqa: E402  (a test helper module next to this file)
from hmas.cli import main  # noqa: E402
from hmas.scenarios.registry import unregister  # noqa: E402


@pytest.fixture()
def toy():
    toys.register_toy()
    yield toys.TOY_NAME
    unregister(toys.TOY_NAME)


def _cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _one_line_exit_2(code: int, err: str) -> str:
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("hmas: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _toy_cli(out: Path, *extra: str) -> list[str]:
    return ["reproduce", "toy", "--out", str(out), "--runs", "10", "--backend", "serial",
            "--no-progress", *extra]


def _rows(db: Path) -> list[tuple]:
    with sqlite3.connect(db, timeout=10) as con:
        return con.execute("SELECT run_index, status, metrics FROM runs ORDER BY run_index"
                           ).fetchall()


@pytest.fixture()
def tmpfs(tmp_path):
    """A mount point factory for small tmpfs file systems (skips where mount is refused)."""
    mounted: list[Path] = []

    def make(size: str = "1m", ro: bool = False) -> Path:
        mnt = tmp_path / f"fs{len(mounted)}"
        mnt.mkdir()
        opts = f"size={size}" + (",ro" if ro else "")
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(mnt)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode})")
        mounted.append(mnt)
        return mnt

    yield make
    for mnt in reversed(mounted):
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


# ----------------------------------------------------------------------------- damaged stores


def _previous_run(tmp_path: Path, capsys) -> tuple[Path, dict]:
    out = tmp_path / "o"
    code, _, err = _cli(capsys, *_toy_cli(out))
    assert code == 0, err
    sub = out / "toy"
    return out, {f: (sub / f).read_bytes() for f in ("results.json", "meta.json",
                                                    "config.json")}


def _damage(db: Path, how: str) -> None:
    if how == "garbage":
        db.write_bytes(b"this is not a database at all\n" * 200)
    elif how == "truncated":
        data = db.read_bytes()
        db.write_bytes(data[: len(data) // 3])
    elif how == "bad-json-row":
        with sqlite3.connect(db) as con:
            con.execute("UPDATE runs SET metrics='{\"i\": 1, oops' WHERE run_index=4")
    elif how == "bad-status-row":
        with sqlite3.connect(db) as con:
            con.execute("UPDATE runs SET status='weird' WHERE run_index=2")
    for side in ("-wal", "-shm"):  # the damage must be what the next reader sees
        if how in ("garbage", "truncated"):
            Path(str(db) + side).unlink(missing_ok=True)


@pytest.mark.parametrize("how", ["garbage", "truncated", "bad-json-row", "bad-status-row"])
def test_a_failed_resume_on_a_damaged_store_keeps_the_previous_results(tmp_path, capsys, toy,
                                                                        how):
    out, before = _previous_run(tmp_path, capsys)
    db = out / "toy" / "campaign.db"
    with sqlite3.connect(db) as con:  # fold the WAL into the file first
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    _damage(db, how)
    code, _, err = _cli(capsys, *_toy_cli(out, "--resume"))
    line = _one_line_exit_2(code, err)
    assert "campaign store" in line or "campaign.db" in line
    after = {f: (out / "toy" / f).read_bytes() for f in before}
    assert after == before  # nothing lost, nothing overwritten
    assert not list((out / "toy").glob(".*.prev")) and not list((out / "toy").glob(".*tmp"))
    status = json.loads((out / "status.json").read_text())
    assert status["toy"].startswith("failed:")


def test_a_bad_json_row_is_a_typed_store_error_in_the_api(tmp_path):
    from hmas.campaign import StoreError

    db = tmp_path / "c.db"
    run_campaign("j", toys.toy_metrics, {}, 5, 1, db, CampaignOptions(backend="serial",
                                                                      progress=False))
    _damage(db, "bad-json-row")
    with pytest.raises(StoreError, match="damaged"):
        run_campaign("j", toys.toy_metrics, {}, 5, 1, db,
                     CampaignOptions(backend="serial", progress=False, resume=True))
    with ResultStore(db) as st, pytest.raises(StoreError):
        st.campaigns()[0]  # fine
        st.rows("j", st.campaigns()[0]["config_hash"])


# ----------------------------------------------------------------------------- disk full


def test_disk_full_in_the_store_is_one_line_and_resume_completes(tmp_path, capsys, toy,
                                                                 monkeypatch):
    out = tmp_path / "o"
    real_init = ResultStore.__init__
    calls = {"n": 0}

    class FullAfterFour:
        """The store's connection, refusing inserts like SQLite does on a full disk."""

        def __init__(self, con):
            self._con = con

        def execute(self, sql, *a):
            if sql.startswith("INSERT OR REPLACE INTO runs"):
                calls["n"] += 1
                if calls["n"] > 4:
                    raise sqlite3.OperationalError("database or disk is full")
            return self._con.execute(sql, *a)

        def __getattr__(self, name):
            return getattr(self._con, name)

        def __enter__(self):
            return self._con.__enter__()

        def __exit__(self, *exc):
            return self._con.__exit__(*exc)

    def init(self, path):
        real_init(self, path)
        self._con = FullAfterFour(self._con)

    monkeypatch.setattr(ResultStore, "__init__", init)
    code, _, err = _cli(capsys, *_toy_cli(out))
    line = _one_line_exit_2(code, err)
    assert "disk full" in line and calls["n"] == 5
    monkeypatch.setattr(ResultStore, "__init__", real_init)
    code, _, err = _cli(capsys, *_toy_cli(out, "--resume"))
    assert code == 0, err
    ref = tmp_path / "ref"
    assert _cli(capsys, *_toy_cli(ref))[0] == 0
    assert _rows(out / "toy" / "campaign.db") == _rows(ref / "toy" / "campaign.db")


def test_disk_full_on_a_real_small_filesystem(tmp_path, capsys, toy, tmpfs):
    mnt = tmpfs("4m")
    out = mnt / "o"
    filler = mnt / "filler"
    with open(filler, "wb") as fh:  # leave a few pages: the store fills it mid-campaign
        try:
            fh.write(b"\0" * (4 * 1024 * 1024 - 64 * 1024))
        except OSError:
            pass
    code, _, err = _cli(capsys, "reproduce", "toy", "--out", str(out), "--runs", "200",
                        "--backend", "serial", "--no-progress")
    line = _one_line_exit_2(code, err)
    assert "disk full" in line or "No space" in line
    assert not [p for p in out.rglob("*tmp*")]  # temporary files cleaned up
    filler.unlink()
    code, _, err = _cli(capsys, "reproduce", "toy", "--out", str(out), "--runs", "200",
                        "--backend", "serial", "--no-progress", "--resume")
    assert code == 0, err
    ref = tmp_path / "ref"
    assert _cli(capsys, "reproduce", "toy", "--out", str(ref), "--runs", "200", "--backend",
                "serial", "--no-progress")[0] == 0
    assert _rows(out / "toy" / "campaign.db") == _rows(ref / "toy" / "campaign.db")


def test_a_full_disk_is_refused_before_any_work(tmp_path, capsys, toy, tmpfs):
    mnt = tmpfs("256k")
    with open(mnt / "filler", "wb") as fh:
        try:
            fh.write(b"\0" * (1024 * 1024))
        except OSError:
            pass
    code, _, err = _cli(capsys, *_toy_cli(mnt / "o"))
    assert "--out" in _one_line_exit_2(code, err)


def test_array_write_failure_leaves_no_temporary_file(tmp_path, monkeypatch):
    from hmas.campaign import StoreError

    def boom(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    with ResultStore(tmp_path / "c.db") as st:
        monkeypatch.setattr(os, "fsync", boom)
        with pytest.raises(StoreError, match="disk full"):
            st.write_arrays("a", "h", 0, {"x": [1.0, 2.0]})
        monkeypatch.undo()
        assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]


# ----------------------------------------------------------------------------- read-only output


def test_out_under_a_file_is_refused_before_any_work(tmp_path, capsys, toy):
    f = tmp_path / "afile"
    f.write_text("x")
    code, _, err = _cli(capsys, *_toy_cli(f / "sub"))
    assert "--out" in _one_line_exit_2(code, err)
    code, _, err = _cli(capsys, *_toy_cli(f))
    assert "is a file" in _one_line_exit_2(code, err)


def test_out_on_a_read_only_filesystem_is_refused_before_any_work(tmp_path, capsys, toy,
                                                                   tmpfs):
    mnt = tmpfs("1m", ro=True)
    code, _, err = _cli(capsys, *_toy_cli(mnt / "o"))
    line = _one_line_exit_2(code, err)
    assert "--out" in line and "read-only" in line


def test_out_in_a_folder_without_write_permission(tmp_path, capsys, toy, monkeypatch):
    # root ignores file modes, so the refusal of the OS is simulated at open()
    import builtins

    real_open = builtins.open

    def deny(path, *a, **k):
        if ".hmas-write-test" in str(path):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, *a, **k)

    monkeypatch.setattr(builtins, "open", deny)
    code, _, err = _cli(capsys, *_toy_cli(tmp_path / "o"))
    assert "permission denied" in _one_line_exit_2(code, err)


# ----------------------------------------------------------------------------- closed pipe


def _big_framework(tmp_path: Path) -> Path:
    n = 25
    agents = [{"kind": "uav", "position": [float(np.cos(k)), float(np.sin(k)), 0.1 * k]}
              for k in range(n)]
    f = tmp_path / "ring.json"
    f.write_text(json.dumps({"agents": agents,
                             "edges": [[k, (k + 1) % n] for k in range(n)]}))
    return f


@pytest.mark.parametrize("extra", [[], ["--motions"]], ids=["short", "long"])
def test_a_closed_pipe_ends_quietly(tmp_path, extra):
    f = _big_framework(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "hmas", "rigidity", str(f), "--json",
                             *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    head = proc.stdout.read(10)  # like `| head -c 10`
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert head.startswith(b"{")
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert err == ""
    assert proc.returncode in (0, 141)


def test_the_long_output_really_overflows_a_pipe(tmp_path, capsys):
    # the "long" case above must exceed a pipe buffer (64 KiB) to test anything
    assert main(["rigidity", str(_big_framework(tmp_path)), "--json", "--motions"]) == 0
    assert len(capsys.readouterr().out) > 256 * 1024
