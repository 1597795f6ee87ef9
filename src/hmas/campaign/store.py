"""SQLite result store (WAL mode, one transaction per returned chunk of finished runs).

Table ``runs``: ``campaign`` (name), ``run_index``, ``config_hash``, ``seed``, ``status``
(``ok`` | ``error``), ``metrics`` (JSON), ``error`` (message), ``traceback``, ``started``,
``finished``, ``duration_s``, ``worker``, ``arrays`` (path of the run's ``.npz`` file relative
to the database folder, or NULL). Written by the driver process only.

Durability: WAL mode with ``synchronous=NORMAL`` keeps every committed transaction through a
crash of the process (``kill -9``); only a power loss may drop the last few commits. Large
per-run arrays go to ``<db stem>_arrays/<campaign>/<config hash>/run_NNNNNN.npz``, written to a
temporary name and renamed *before* the run's row is committed, so a row never points to a
missing or partial file.

Faults: every SQLite or OS error (a garbage or truncated database, a row whose JSON does not
parse, a full disk, a read-only folder) raises :class:`StoreError` (an
:class:`~hmas.errors.InvalidConfigError`) naming the store and what to do, never a bare
``sqlite3``/``json``/``OSError`` exception; a failed array write leaves no temporary file.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import re
import shutil
import sqlite3
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from hmas.errors import InvalidConfigError, StoreError

__all__ = ["ResultStore", "StoreError", "check_writable_folder", "config_hash",
           "describe_os_error", "to_jsonable", "write_atomic"]


def check_writable_folder(folder: str | Path, what: str) -> None:
    """Create ``folder`` if needed and write, fsync and remove a probe file in it, before any
    work that would write there.

    Raises
    ------
    InvalidConfigError
        ``"<what>: cannot write there (<reason>)"``: a path component is a file, the folder is
        read-only or not permitted, the disk is full.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".hmas-write-test.{os.getpid()}"
        try:
            with open(probe, "wb") as fh:
                fh.write(b"0")
                fh.flush()
                os.fsync(fh.fileno())
        finally:
            probe.unlink(missing_ok=True)
    except OSError as err:
        raise InvalidConfigError(f"{what}: cannot write there ({describe_os_error(err, folder)})"
                                 "; give a path in a writable folder") from err


def write_atomic(path: str | Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` so that a reader never sees a half-written file.

    The bytes (a ``str`` as UTF-8) go to ``.<name>.<pid>.tmp`` beside ``path``, are flushed and
    fsynced, and the temporary file is renamed over ``path`` (:func:`os.replace`): a crash
    keeps the previous file, and on any error the temporary file is removed and the error
    raised. The folder must exist.
    """
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


_LOW_SPACE_BYTES = 256 * 1024


def _nearly_full(path: Path | None) -> bool:
    """True when the file system of ``path`` (or its nearest existing parent) is nearly full."""
    while path is not None and not path.exists():
        if path.parent == path:
            return False
        path = path.parent
    if path is None:
        return False
    try:
        return shutil.disk_usage(path).free < _LOW_SPACE_BYTES
    except OSError:
        return False


def describe_os_error(err: BaseException, path: str | Path | None = None) -> str:
    """A short reason for an OS/SQLite error: ``disk full``, ``read-only``, ... plus the text.

    SQLite reports a full disk while it opens a database as a plain "disk I/O error"; with
    ``path`` given, a nearly full file system there is then reported as ``disk full``.
    """
    text = str(err)
    low = text.lower()
    code = getattr(err, "errno", None)
    io_full = "disk i/o error" in low and _nearly_full(None if path is None else Path(path))
    if code == errno.ENOSPC or "disk is full" in low or "no space" in low or io_full:
        why = "disk full"
    elif code in (errno.EROFS,) or "readonly" in low or "read-only" in low:
        why = "read-only file system or file"
    elif code in (errno.EACCES, errno.EPERM):
        why = "permission denied"
    elif code == errno.ENOTDIR:
        why = "a path component is a file, not a folder"
    elif "not a database" in low or "malformed" in low:
        why = "not a valid hmas store (damaged or not SQLite)"
    else:
        why = type(err).__name__
    return f"{why}: {text}" if text else why

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    campaign TEXT NOT NULL,
    run_index INTEGER NOT NULL,
    config_hash TEXT NOT NULL,
    seed TEXT NOT NULL,
    status TEXT NOT NULL,
    metrics TEXT,
    error TEXT,
    traceback TEXT,
    started REAL,
    finished REAL,
    duration_s REAL,
    worker TEXT,
    arrays TEXT,
    PRIMARY KEY (campaign, config_hash, run_index)
);
CREATE TABLE IF NOT EXISTS campaigns (
    campaign TEXT NOT NULL,
    config_hash TEXT NOT NULL,
    config TEXT NOT NULL,
    seed TEXT NOT NULL,
    runs INTEGER NOT NULL,
    created REAL NOT NULL,
    PRIMARY KEY (campaign, config_hash)
);
"""


def to_jsonable(x: Any) -> Any:
    """Convert numpy scalars/arrays (recursively) to plain Python for JSON.

    Non-finite floats have no JSON form: NaN becomes ``None`` (JSON null; a metric stored so
    reads back as NaN through :meth:`CampaignResult.column`), ``±inf`` the strings ``"inf"`` /
    ``"-inf"``. Paths become strings.
    """
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None if np.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, Path):
        return str(x)
    return x


def config_hash(config: dict) -> str:
    """Stable short hash of a JSON-serialisable config.

    Raises
    ------
    InvalidConfigError
        If the config holds values that cannot be written as JSON.
    """
    try:
        blob = json.dumps(to_jsonable(config), sort_keys=True, separators=(",", ":"))
    except (TypeError, ValueError) as err:
        raise InvalidConfigError(
            f"campaign config must be JSON-serialisable (numbers, strings, lists, dicts, "
            f"numpy arrays): {err}") from err
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


_INSERT_RUN = ("INSERT OR REPLACE INTO runs (campaign, run_index, config_hash, seed, status, "
               "metrics, error, traceback, started, finished, duration_s, worker, arrays) "
               "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)")


def _run_params(name: str, chash: str, index: int, seed: int, status: str,
                metrics: dict | str | None, error: str | None, tb: str | None, started: float,
                finished: float, worker: str = "", arrays: str | None = None) -> tuple:
    """The values of one ``runs`` row (metrics encoded as JSON unless already a string)."""
    if metrics is not None and not isinstance(metrics, str):
        metrics = json.dumps(to_jsonable(metrics))
    return (name, int(index), chash, str(seed), status, metrics, error, tb, started, finished,
            finished - started, worker or str(os.getpid()), arrays)


class ResultStore:
    """A campaign result database at ``path`` (created if missing)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise InvalidConfigError(
                f"campaign store {self.path} is a directory; give a file path such as "
                f"{self.path / 'campaign.db'}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise StoreError(
                f"cannot create the folder of campaign store {self.path} "
                f"({describe_os_error(err)}); give a path in a writable folder") from err
        try:
            self._con = sqlite3.connect(str(self.path), timeout=60.0)
            self._con.execute("PRAGMA journal_mode=WAL")
            self._con.execute("PRAGMA synchronous=NORMAL")
            self._con.executescript(_SCHEMA)
            cols = {r[1] for r in self._con.execute("PRAGMA table_info(runs)").fetchall()}
            if "arrays" not in cols:  # databases written before per-run array files existed
                self._con.execute("ALTER TABLE runs ADD COLUMN arrays TEXT")
            self._con.commit()
        except (sqlite3.Error, OSError) as err:
            raise StoreError(
                f"cannot use {self.path} as a campaign store "
                f"({describe_os_error(err, self.path)}); give "
                "a new path or a store written by hmas") from err

    @contextmanager
    def _guard(self, doing: str) -> Iterator[None]:
        """Turn SQLite / OS / JSON errors while ``doing`` into one :class:`StoreError`."""
        try:
            yield
        except (sqlite3.Error, OSError) as err:
            raise StoreError(
                f"campaign store {self.path}: cannot {doing} "
                f"({describe_os_error(err, self.path)}); runs "
                "committed before this are kept: fix the cause and resume, or give a new "
                "path") from err
        except ValueError as err:  # json.JSONDecodeError is a ValueError
            raise StoreError(
                f"campaign store {self.path}: a stored row is damaged and cannot be read while "
                f"trying to {doing} ({type(err).__name__}: {err}); give a new --out / store "
                "path, or delete the damaged store to recompute its runs") from err

    def close(self) -> None:
        """Close the connection."""
        try:
            self._con.close()
        except sqlite3.Error:  # pragma: no cover - nothing left to save
            pass

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def register_campaign(self, name: str, chash: str, config: dict, seed: int, runs: int) -> None:
        """Record a campaign's config (idempotent; ``runs`` is updated to the latest)."""
        with self._guard("record the campaign"), self._con:
            self._con.execute(
                "INSERT INTO campaigns VALUES (?, ?, ?, ?, ?, ?) "
                "ON CONFLICT(campaign, config_hash) DO UPDATE SET runs=excluded.runs",
                (name, chash, json.dumps(to_jsonable(config), sort_keys=True), str(seed), runs,
                 time.time()),
            )

    def done_indices(self, name: str, chash: str, ok_only: bool = False) -> set[int]:
        """Run indices already stored (ok or error; only ok with ``ok_only``)."""
        sql = "SELECT run_index FROM runs WHERE campaign=? AND config_hash=?"
        if ok_only:
            sql += " AND status='ok'"
        with self._guard("read the stored runs"):
            cur = self._con.execute(sql, (name, chash))
            return {int(r[0]) for r in cur.fetchall()}

    def clear(self, name: str, chash: str) -> None:
        """Forget the stored runs of a campaign (a fresh, non-resumed run)."""
        with self._guard("clear the campaign"), self._con:
            self._con.execute("DELETE FROM runs WHERE campaign=? AND config_hash=?", (name, chash))

    def write(self, name: str, chash: str, index: int, seed: int, status: str,
              metrics: dict | str | None, error: str | None, tb: str | None, started: float,
              finished: float, worker: str = "", arrays: str | None = None) -> None:
        """Store one finished run in its own transaction.

        ``metrics`` is a JSON-serialisable dict or an already encoded JSON string;
        ``arrays`` the relative path returned by :meth:`write_arrays`.
        """
        with self._guard(f"store run {index}"), self._con:
            self._con.execute(_INSERT_RUN, _run_params(name, chash, index, seed, status, metrics,
                                                       error, tb, started, finished, worker,
                                                       arrays))

    def write_many(self, name: str, chash: str, rows: list[tuple]) -> None:
        """Store several finished runs (e.g. one returned chunk) in one transaction.

        Each row is ``(index, seed, status, metrics, error, traceback, started, finished,
        worker, arrays)`` as the arguments of :meth:`write`. One commit instead of one per
        run (a commit costs 0.1-0.3 ms even without an fsync). If a row cannot be stored, the
        rows before it are still committed (a failed statement does not undo them) and the
        error is raised, so no finished run that could be written is lost.
        """
        if not rows:
            return
        with self._guard(f"store runs {rows[0][0]}-{rows[-1][0]}"):
            try:
                for row in rows:
                    self._con.execute(_INSERT_RUN, _run_params(name, chash, *row))
            except BaseException:
                try:
                    self._con.commit()  # keep the rows inserted before the failing one
                except sqlite3.Error:  # pragma: no cover - the transaction is gone
                    pass
                raise
            self._con.commit()

    def arrays_dir(self, name: str, chash: str) -> Path:
        """Folder of the per-run array files of a campaign (not created here)."""
        safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "campaign"
        return self.path.parent / f"{self.path.stem}_arrays" / safe / chash

    def write_arrays(self, name: str, chash: str, index: int,
                     arrays: Mapping[str, np.ndarray]) -> str:
        """Write a run's arrays as ``.npz`` (temporary name, then atomic rename).

        Returns the path relative to the database folder, to pass to :meth:`write`.
        """
        folder = self.arrays_dir(name, chash)
        final = folder / f"run_{int(index):06d}.npz"
        buf = io.BytesIO()
        np.savez(buf, **{str(k): np.asarray(v) for k, v in arrays.items()})
        with self._guard(f"write the arrays of run {index}"):
            folder.mkdir(parents=True, exist_ok=True)
            write_atomic(final, buf.getvalue())
        return str(final.relative_to(self.path.parent))

    def load_arrays(self, relpath: str) -> dict[str, np.ndarray]:
        """Read back a run's arrays from the path stored in its row."""
        with self._guard(f"read the array file {relpath}"):
            with np.load(self.path.parent / relpath) as z:
                return {k: z[k] for k in z.files}

    def iter_rows(self, name: str, chash: str) -> Iterator[dict]:
        """Stored runs of a campaign, ordered by run index, one at a time."""
        with self._guard("read the stored runs"):
            cur = self._con.execute(
                "SELECT run_index, seed, status, metrics, error, traceback, duration_s, "
                "worker, arrays FROM runs WHERE campaign=? AND config_hash=? "
                "ORDER BY run_index", (name, chash),
            )
            for idx, seed, status, metrics, error, tb, dur, worker, arrays in cur:
                if status not in ("ok", "error"):
                    raise ValueError(f"run {idx} has status {status!r} (accepted: ok, error)")
                m = None if metrics is None else json.loads(metrics)
                if status == "ok" and not isinstance(m, dict):
                    raise ValueError(f"run {idx} is 'ok' but its metrics are not a JSON object")
                yield {
                    "run_index": int(idx), "seed": int(seed), "status": status, "metrics": m,
                    "error": error, "traceback": tb, "duration_s": dur, "worker": worker,
                    "arrays": arrays,
                }

    def rows(self, name: str, chash: str) -> list[dict]:
        """All stored runs of a campaign, ordered by run index."""
        return list(self.iter_rows(name, chash))

    def counts(self, name: str, chash: str) -> dict[str, int]:
        """Number of stored runs per status (``{"ok": n, "error": m}``)."""
        with self._guard("count the stored runs"):
            cur = self._con.execute(
                "SELECT status, COUNT(*) FROM runs WHERE campaign=? AND config_hash=? "
                "GROUP BY status", (name, chash))
            return {s: int(n) for s, n in cur.fetchall()}

    def campaigns(self) -> list[dict]:
        """All campaigns recorded in this store."""
        with self._guard("list the campaigns"):
            cur = self._con.execute(
                "SELECT campaign, config_hash, config, seed, runs FROM campaigns")
            return [
                {"campaign": c, "config_hash": h, "config": json.loads(cfg), "seed": int(s),
                 "runs": int(r)}
                for c, h, cfg, s, r in cur.fetchall()
            ]
