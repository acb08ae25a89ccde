"""The content-addressed cache: one directory per (stage, item) key, and an index.

Layout under the cache root::

    objects/ab/abcdef.../   a published entry: the stage's files + .entry.json
    tmp/                    tasks being written (never looks complete)
    logs/                   tracebacks of crashed tasks
    locks/                  per-key locks, so two runs do not compute one task twice
    index.sqlite            key -> output hash; last key per (pipeline, stage, item);
                            memo of file and code hashes
    lock                    shared by runs, exclusive for ``runner clean``

An entry is published by renaming a fully written, fsynced temp directory onto its key:
a killed run leaves only a temp directory, which the next run removes. The index is a
memo: an entry directory missing from it is adopted from its ``.entry.json``. Nothing is
ever unpickled; artifacts are whatever open formats the stages write.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import socket
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path

from runner.errors import RunnerError
from runner.fingerprint import StatKey, hash_tree, sha256_file, stat_key

MANIFEST = ".entry.json"
HOST = socket.gethostname()


def entry_dir(root: Path, key: str) -> Path:
    return Path(os.path.join(root, "objects", key[:2], key))


def output_hash(folder: Path) -> str:
    """Hash of a task's outputs: relative names and contents, manifest excluded."""
    h = hashlib.sha256()
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames.sort()
        for name in sorted(filenames):
            p = Path(dirpath) / name
            rel = p.relative_to(folder).as_posix()
            if rel == MANIFEST:
                continue
            h.update(f"{rel}\0{sha256_file(p)}\n".encode())
    return h.hexdigest()


def new_temp_dir(root: Path, key: str) -> Path:
    """A fresh folder a task writes into; its name says which host and process own it."""
    path = root / "tmp" / f"{key}.{HOST}.{os.getpid()}.{time.monotonic_ns()}"
    path.mkdir(parents=True)
    return path


def _fsync_tree(folder: Path) -> None:
    for dirpath, _, filenames in os.walk(folder):
        for name in filenames:
            fd = os.open(Path(dirpath) / name, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        _fsync_dir(Path(dirpath))


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def publish(root: Path, key: str, tmp: Path, meta: dict, replace: bool = False) -> str:
    """Atomically move a finished temp folder to its key; return the output hash.

    When another run published the same key first, its entry wins and ours is dropped
    (same key means same inputs, code and params), unless ``replace`` (``--force``).
    """
    out_hash = output_hash(tmp)
    (tmp / MANIFEST).write_text(
        json.dumps({**meta, "key": key, "out_hash": out_hash}, sort_keys=True)
    )
    _fsync_tree(tmp)
    final = entry_dir(root, key)
    final.parent.mkdir(parents=True, exist_ok=True)
    if replace and final.exists():
        old = final.with_name(f"{key}.old.{os.getpid()}")
        os.rename(final, old)
        shutil.rmtree(old, ignore_errors=True)
    try:
        os.rename(tmp, final)
    except OSError:
        if not (final / MANIFEST).is_file():
            raise
        shutil.rmtree(tmp, ignore_errors=True)
        return read_manifest(final)["out_hash"]
    _fsync_dir(final.parent)
    return out_hash


def read_manifest(folder: Path) -> dict:
    return json.loads((folder / MANIFEST).read_text())


@contextlib.contextmanager
def key_lock(root: Path, key: str) -> Iterator[None]:
    """Hold a per-key lock so a concurrent run waits for this task instead of redoing it."""
    path = root / "locks" / f"{key}.lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        # filesystems without flock (some NFS) raise OSError: the atomic rename still protects
        with contextlib.suppress(OSError):
            fcntl.flock(f, fcntl.LOCK_EX)
        yield


class Cache:
    """The driver's view of the cache: index lookups, file-hash memo, output links."""

    def __init__(self, root: Path) -> None:
        self.root = root
        for sub in ("objects", "tmp", "logs", "locks"):
            (root / sub).mkdir(parents=True, exist_ok=True)
        self._lock_file = open(root / "lock", "a")  # noqa: SIM115 (held for the session's life)
        self.db = sqlite3.connect(root / "index.sqlite", timeout=60, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        self.db.executescript(
            """
            CREATE TABLE IF NOT EXISTS entries(key TEXT PRIMARY KEY, out_hash TEXT, stage TEXT,
                item TEXT, seconds REAL, created REAL);
            CREATE TABLE IF NOT EXISTS last(pipeline TEXT, stage TEXT, item TEXT, key TEXT,
                parts TEXT, PRIMARY KEY(pipeline, stage, item));
            CREATE TABLE IF NOT EXISTS file_hashes(path TEXT PRIMARY KEY, mtime_ns INTEGER,
                size INTEGER, hash TEXT);
            CREATE TABLE IF NOT EXISTS code_hashes(path TEXT PRIMARY KEY, mtime_ns INTEGER,
                size INTEGER, digest TEXT, imports TEXT);
            """
        )
        self._entries = dict(self.db.execute("SELECT key, out_hash FROM entries"))
        self._present = self._published_keys()
        self._file_memo: dict[StatKey, str] = {
            (p, m, s): h
            for p, m, s, h in self.db.execute("SELECT path, mtime_ns, size, hash FROM file_hashes")
        }
        self.code_memo: dict[StatKey, tuple[str, list]] = {
            (p, m, s): (d, [tuple(i) for i in json.loads(imp)])
            for p, m, s, d, imp in self.db.execute(
                "SELECT path, mtime_ns, size, digest, imports FROM code_hashes"
            )
        }
        self._code_memo_size = len(self.code_memo)
        self._pending: list[tuple[str, tuple]] = []

    # locking ---------------------------------------------------------------------------
    def lock_shared(self) -> None:
        fcntl.flock(self._lock_file, fcntl.LOCK_SH)

    def lock_exclusive(self) -> None:
        try:
            fcntl.flock(self._lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunnerError(
                f"{self.root}: a run is using this cache; try again when it ends"
            ) from None

    # entries ---------------------------------------------------------------------------
    def _published_keys(self) -> set[str]:
        """Keys of every entry folder on disk: one listing per shard, not a stat per key."""
        keys: set[str] = set()
        with os.scandir(self.root / "objects") as shards:
            for shard in shards:
                if shard.is_dir():
                    keys.update(name for name in os.listdir(shard.path) if "." not in name)
        return keys

    def lookup(self, key: str) -> str | None:
        """Output hash of a published entry, or None."""
        if key not in self._present:
            if not entry_dir(self.root, key).is_dir():  # published since start by another run?
                return None
            self._present.add(key)
        out_hash = self._entries.get(key)
        if out_hash is not None:
            return out_hash
        folder = entry_dir(self.root, key)
        if (folder / MANIFEST).is_file():  # published by a run that died before indexing it
            meta = read_manifest(folder)
            self.record(
                key,
                meta["out_hash"],
                meta.get("stage", ""),
                meta.get("item", ""),
                meta.get("seconds", 0.0),
            )
            return meta["out_hash"]
        return None

    def record(self, key: str, out_hash: str, stage: str, item: str, seconds: float) -> None:
        self._entries[key] = out_hash
        self._present.add(key)
        self._pending.append(
            (
                "INSERT OR REPLACE INTO entries VALUES(?,?,?,?,?,?)",
                (key, out_hash, stage, item, seconds, time.time()),
            )
        )

    def record_last(self, pipeline: str, stage: str, item: str, key: str, parts: dict) -> None:
        self._pending.append(
            (
                "INSERT OR REPLACE INTO last VALUES(?,?,?,?,?)",
                (pipeline, stage, item, key, json.dumps(parts)),
            )
        )

    def last_keys(self, pipeline: str) -> dict[tuple[str, str], str]:
        """(stage, item) -> key of the last successful run of each task of a pipeline."""
        rows = self.db.execute("SELECT stage, item, key FROM last WHERE pipeline=?", (pipeline,))
        return {(stage, item): key for stage, item, key in rows}

    def last(self, pipeline: str, stage: str, item: str) -> tuple[str, dict] | None:
        row = self.db.execute(
            "SELECT key, parts FROM last WHERE pipeline=? AND stage=? AND item=?",
            (pipeline, stage, item),
        ).fetchone()
        return (row[0], json.loads(row[1])) if row else None

    def last_all(self, pipeline: str) -> dict[tuple[str, str], tuple[str, str]]:
        """(stage, item) -> (key, parts as JSON text) of every task's last successful run."""
        rows = self.db.execute(
            "SELECT stage, item, key, parts FROM last WHERE pipeline=?", (pipeline,)
        )
        return {(stage, item): (key, parts) for stage, item, key, parts in rows}

    def flush(self) -> None:
        """Write pending index rows and new hash memos in one transaction."""
        new_code = list(self.code_memo.items())[self._code_memo_size :]
        if not self._pending and not new_code:
            return
        with self._transaction() as db:
            for sql, args in self._pending:
                db.execute(sql, args)
            db.executemany(
                "INSERT OR REPLACE INTO code_hashes VALUES(?,?,?,?,?)",
                [(p, m, s, d, json.dumps(i)) for (p, m, s), (d, i) in new_code],
            )
        self._pending.clear()
        self._code_memo_size = len(self.code_memo)

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield self.db
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    # input hashing ---------------------------------------------------------------------
    def file_hash(self, path: Path) -> str:
        """sha256 of a file, remembered by (path, mtime, size) across runs."""
        key = stat_key(path)
        digest = self._file_memo.get(key)
        if digest is None:
            digest = sha256_file(path)
            self._file_memo[key] = digest
            self._pending.append(
                ("INSERT OR REPLACE INTO file_hashes VALUES(?,?,?,?)", (*key, digest))
            )
        return digest

    def tree_hash(self, path: Path) -> str:
        return hash_tree(path, self.file_hash)

    # housekeeping ----------------------------------------------------------------------
    def remove_dead_temps(self) -> None:
        """Drop temp folders of processes on this host that no longer run."""
        for tmp in (self.root / "tmp").iterdir():
            parts = tmp.name.partition(".")[2].rsplit(".", 2)  # KEY.HOST.PID.NS; HOST may hold dots
            if len(parts) != 3 or parts[0] != HOST or not parts[1].isdigit():
                continue
            try:
                os.kill(int(parts[1]), 0)
            except ProcessLookupError:
                shutil.rmtree(tmp, ignore_errors=True)
            except PermissionError:  # alive, another user's
                continue

    def clean(self, keep: set[str]) -> tuple[int, int]:
        """Delete every entry whose key is not in ``keep``; return (removed, bytes freed)."""
        removed = freed = 0
        for shard in (self.root / "objects").iterdir():
            for folder in shard.iterdir():
                if folder.name in keep:
                    continue
                freed += sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
                shutil.rmtree(folder)
                removed += 1
            if not any(shard.iterdir()):
                shard.rmdir()
        with self._transaction() as db:
            db.execute(
                "DELETE FROM entries WHERE key NOT IN (SELECT value FROM json_each(?))",
                (json.dumps(sorted(keep)),),
            )
        self._entries = {k: v for k, v in self._entries.items() if k in keep}
        self._present &= keep
        for lock in (self.root / "locks").iterdir():
            lock.unlink(missing_ok=True)
        return removed, freed

    def close(self) -> None:
        self.flush()
        self.db.close()
        self._lock_file.close()


def link_output(outputs_dir: Path, stage: str, item: str, target: Path) -> None:
    """Point ``outputs/<stage>/<item>`` at a cache entry (relative symlink, atomic swap)."""
    link = outputs_dir / stage / item
    rel = os.path.relpath(target, link.parent)
    with contextlib.suppress(OSError):  # no link yet
        if os.readlink(link) == rel:
            return
    link.parent.mkdir(parents=True, exist_ok=True)
    tmp = link.parent / f".{item}.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)
    os.symlink(rel, tmp)
    if link.is_dir() and not link.is_symlink():
        shutil.rmtree(link)
    os.replace(tmp, link)


def remove_dangling_views(outputs_dir: Path) -> int:
    """Drop ``outputs/<stage>/<item>`` links whose cache entry is gone (after ``clean``)."""
    removed = 0
    for link in outputs_dir.glob("*/*"):
        if link.is_symlink() and not link.exists():
            link.unlink()
            removed += 1
    return removed


def unlink_output(outputs_dir: Path, stage: str, item: str) -> None:
    """Remove a stale ``outputs/<stage>/<item>`` view (its task failed this time)."""
    link = outputs_dir / stage / item
    if link.is_symlink():
        link.unlink()
