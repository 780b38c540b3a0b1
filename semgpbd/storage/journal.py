"""The session journal: an append-only SQLite store (WAL mode) of everything a session sees.

Raw EMG chunks, estimates (CC-level, closure), robot state, FSM events and feedback commands
are appended as they happen and committed at least every ``commit_interval_s`` (100 ms) of
wall time, so a crash or SIGKILL loses at most the last 100 ms: SQLite in WAL mode keeps
every committed transaction across a process crash. ``JournalReader`` opens a journal (even
one whose writer was killed) read-only and gives the streams back as arrays.

This is storage, so it may keep wall time (the commit cadence); sample times inside the rows
are whatever clock the session runs on.
"""

from __future__ import annotations

import json
import os
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np

from semgpbd.clock import Clock, MonotonicClock
from semgpbd.errors import ProgramFormatError

__all__ = ["JOURNAL_VERSION", "SessionJournal", "JournalReader"]

JOURNAL_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS emg (id INTEGER PRIMARY KEY, seq INTEGER NOT NULL, t0 REAL NOT NULL,
    t1 REAL NOT NULL, n INTEGER NOT NULL, channels INTEGER NOT NULL, data BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS estimate (id INTEGER PRIMARY KEY, t REAL NOT NULL, cc REAL NOT NULL,
    closure REAL NOT NULL);
CREATE TABLE IF NOT EXISTS robot (id INTEGER PRIMARY KEY, t REAL NOT NULL, x REAL, y REAL, z REAL,
    qx REAL, qy REAL, qz REAL, qw REAL, fx REAL, fy REAL, fz REAL, mode TEXT, compliance REAL,
    gripper_closed INTEGER);
CREATE TABLE IF NOT EXISTS event (id INTEGER PRIMARY KEY, t REAL NOT NULL, kind TEXT NOT NULL,
    doc TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS feedback (id INTEGER PRIMARY KEY, t REAL NOT NULL, op TEXT NOT NULL,
    pattern TEXT, intensity REAL);
"""


class SessionJournal:
    """Append-only writer. Use as a context manager; ``maybe_commit()`` every loop tick."""

    def __init__(self, path: str | os.PathLike, *, meta: dict[str, Any] | None = None,
                 commit_interval_s: float = 0.1, clock: Clock | None = None) -> None:
        if not commit_interval_s > 0:
            raise ValueError(f"commit_interval_s must be > 0, got {commit_interval_s}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            raise FileExistsError(f"journal {self.path} already exists; journals are append-only "
                                  "records of one session, choose a new path")
        self._db = sqlite3.connect(str(self.path), isolation_level="DEFERRED", check_same_thread=False)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(_SCHEMA)
        rows = {"format": "semgpbd.journal", "version": str(JOURNAL_VERSION)}
        rows.update({k: json.dumps(v) for k, v in (meta or {}).items()})
        self._db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)", rows.items())
        self._db.commit()
        self._clock = clock or MonotonicClock()
        self._interval = commit_interval_s
        self._last_commit = self._clock.now()
        self._pending = 0
        self._closed = False

    # -- appends -------------------------------------------------------------------------
    def append_emg(self, t: np.ndarray, sequence: int, data: np.ndarray) -> None:
        d = np.ascontiguousarray(data, dtype="<f4")
        self._db.execute("INSERT INTO emg (seq, t0, t1, n, channels, data) VALUES (?, ?, ?, ?, ?, ?)",
                         (int(sequence), float(t[0]), float(t[-1]), d.shape[0], d.shape[1], d.tobytes()))
        self._touch()

    def append_estimates(self, t: np.ndarray, cc: np.ndarray, closure: np.ndarray, every: int = 1) -> None:
        rows = zip(np.asarray(t)[::every].tolist(), np.asarray(cc)[::every].tolist(),
                   np.asarray(closure)[::every].tolist())
        self._db.executemany("INSERT INTO estimate (t, cc, closure) VALUES (?, ?, ?)", rows)
        self._touch()

    def append_robot(self, t: float, position, orientation, force=(0.0, 0.0, 0.0), *, mode: str = "",
                     compliance: float = 0.0, gripper_closed: bool = False) -> None:
        self._db.execute("INSERT INTO robot (t, x, y, z, qx, qy, qz, qw, fx, fy, fz, mode, compliance, "
                         "gripper_closed) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                         (float(t), *map(float, position), *map(float, orientation), *map(float, force),
                          mode, float(compliance), int(bool(gripper_closed))))
        self._touch()

    def append_event(self, t: float, kind: str, doc: dict[str, Any]) -> None:
        self._db.execute("INSERT INTO event (t, kind, doc) VALUES (?, ?, ?)",
                         (float(t), kind, json.dumps(doc, default=str)))
        self._touch()

    def append_feedback(self, t: float, op: str, pattern: str | None = None, intensity: float = 0.0) -> None:
        self._db.execute("INSERT INTO feedback (t, op, pattern, intensity) VALUES (?, ?, ?, ?)",
                         (float(t), op, pattern, float(intensity)))
        self._touch()

    def set_meta(self, key: str, value: Any) -> None:
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value)))
        self._touch()

    # -- durability ------------------------------------------------------------------------
    def _touch(self) -> None:
        self._pending += 1
        self.maybe_commit()

    def maybe_commit(self) -> None:
        """Commit if the last commit is ``commit_interval_s`` old (call every loop tick)."""
        if self._pending and self._clock.now() - self._last_commit >= self._interval:
            self.commit()

    def commit(self) -> None:
        self._db.commit()
        self._pending = 0
        self._last_commit = self._clock.now()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.commit()
            self._db.close()

    def __enter__(self) -> "SessionJournal":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class JournalReader:
    """Read a journal back (read-only; works on one whose writer died)."""

    def __init__(self, path: str | os.PathLike) -> None:
        p = Path(path)
        if not p.is_file():
            raise ProgramFormatError(f"journal {p} does not exist", path=str(p))
        try:
            self._db = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
            meta = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError as exc:
            raise ProgramFormatError(f"{p} is not a semgpbd journal: {exc}", path=str(p)) from None
        if meta.get("format") != "semgpbd.journal":
            raise ProgramFormatError(f"{p} is not a semgpbd journal (format {meta.get('format')!r})",
                                     field="format", path=str(p))
        if meta.get("version") != str(JOURNAL_VERSION):
            raise ProgramFormatError(f"journal {p} has version {meta.get('version')}; this semgpbd "
                                     f"reads {JOURNAL_VERSION}", field="version", path=str(p))
        self.path = p
        self.meta = {k: (json.loads(v) if k not in ("format", "version") else v) for k, v in meta.items()}

    def emg(self) -> tuple[np.ndarray, np.ndarray]:
        """(first-sample times [chunks], samples [n, channels] float32) of every EMG chunk."""
        rows = self._db.execute("SELECT t0, n, channels, data FROM emg ORDER BY id").fetchall()
        if not rows:
            return np.empty(0), np.empty((0, 0), np.float32)
        data = np.concatenate([np.frombuffer(d, "<f4").reshape(n, c) for _, n, c, d in rows])
        return np.array([r[0] for r in rows]), data

    def estimates(self) -> dict[str, np.ndarray]:
        rows = np.array(self._db.execute("SELECT t, cc, closure FROM estimate ORDER BY id").fetchall(),
                        dtype=float).reshape(-1, 3)
        return {"t": rows[:, 0], "cc": rows[:, 1], "closure": rows[:, 2]}

    def robot(self) -> dict[str, np.ndarray]:
        cur = self._db.execute("SELECT t, x, y, z, qx, qy, qz, qw, fx, fy, fz, compliance, gripper_closed, "
                               "mode FROM robot ORDER BY id")
        rows = cur.fetchall()
        num = np.array([r[:13] for r in rows], dtype=float).reshape(-1, 13)
        return {"t": num[:, 0], "position": num[:, 1:4], "orientation": num[:, 4:8],
                "force": num[:, 8:11], "compliance": num[:, 11], "gripper_closed": num[:, 12] > 0,
                "mode": [r[13] for r in rows]}

    def events(self) -> list[dict[str, Any]]:
        return [dict(json.loads(d), t=t, kind=k) for t, k, d in
                self._db.execute("SELECT t, kind, doc FROM event ORDER BY id").fetchall()]

    def feedback(self) -> list[dict[str, Any]]:
        return [{"t": t, "op": op, "pattern": p, "intensity": i} for t, op, p, i in
                self._db.execute("SELECT t, op, pattern, intensity FROM feedback ORDER BY id").fetchall()]

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> "JournalReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
