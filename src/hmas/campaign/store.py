"""SQLite result store (WAL mode, one transaction per finished run).

Table ``runs``: ``campaign`` (name), ``run_index``, ``config_hash``, ``seed``, ``status``
(``ok`` | ``error``), ``metrics`` (JSON), ``error`` (message), ``traceback``, ``started``,
``finished``, ``duration_s``, ``worker``. Written by the driver process only.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ResultStore", "config_hash", "to_jsonable"]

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
    """Convert numpy scalars/arrays (recursively) to plain Python for JSON."""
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
    """Stable short hash of a JSON-serialisable config."""
    blob = json.dumps(to_jsonable(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


class ResultStore:
    """A campaign result database at ``path`` (created if missing)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = sqlite3.connect(str(self.path), timeout=60.0)
        self._con.execute("PRAGMA journal_mode=WAL")
        self._con.execute("PRAGMA synchronous=NORMAL")
        self._con.executescript(_SCHEMA)
        self._con.commit()

    def close(self) -> None:
        """Close the connection."""
        self._con.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def register_campaign(self, name: str, chash: str, config: dict, seed: int, runs: int) -> None:
        """Record a campaign's config (idempotent)."""
        with self._con:
            self._con.execute(
                "INSERT OR IGNORE INTO campaigns VALUES (?, ?, ?, ?, ?, ?)",
                (name, chash, json.dumps(to_jsonable(config), sort_keys=True), str(seed), runs,
                 time.time()),
            )

    def done_indices(self, name: str, chash: str) -> set[int]:
        """Run indices already stored (ok or error) for this campaign and config."""
        cur = self._con.execute(
            "SELECT run_index FROM runs WHERE campaign=? AND config_hash=?", (name, chash)
        )
        return {int(r[0]) for r in cur.fetchall()}

    def clear(self, name: str, chash: str) -> None:
        """Forget the stored runs of a campaign (a fresh, non-resumed run)."""
        with self._con:
            self._con.execute("DELETE FROM runs WHERE campaign=? AND config_hash=?", (name, chash))

    def write(self, name: str, chash: str, index: int, seed: int, status: str,
              metrics: dict | None, error: str | None, tb: str | None, started: float,
              finished: float, worker: str = "") -> None:
        """Store one finished run in its own transaction."""
        with self._con:
            self._con.execute(
                "INSERT OR REPLACE INTO runs VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                (name, chash, index, str(seed), status,
                 None if metrics is None else json.dumps(to_jsonable(metrics)),
                 error, tb, started, finished, finished - started, worker or str(os.getpid())),
            )

    def rows(self, name: str, chash: str) -> list[dict]:
        """All stored runs of a campaign, ordered by run index."""
        cur = self._con.execute(
            "SELECT run_index, seed, status, metrics, error, traceback, duration_s FROM runs "
            "WHERE campaign=? AND config_hash=? ORDER BY run_index",
            (name, chash),
        )
        out = []
        for idx, seed, status, metrics, error, tb, dur in cur.fetchall():
            out.append({
                "run_index": int(idx), "seed": int(seed), "status": status,
                "metrics": None if metrics is None else json.loads(metrics),
                "error": error, "traceback": tb, "duration_s": dur,
            })
        return out

    def campaigns(self) -> list[dict]:
        """All campaigns recorded in this store."""
        cur = self._con.execute("SELECT campaign, config_hash, config, seed, runs FROM campaigns")
        return [
            {"campaign": c, "config_hash": h, "config": json.loads(cfg), "seed": int(s),
             "runs": int(r)}
            for c, h, cfg, s, r in cur.fetchall()
        ]
