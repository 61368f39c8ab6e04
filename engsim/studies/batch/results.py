"""The resumable results store: ``results.jsonl`` of a results folder, locked, appended whole lines.

Results stream to ``results.jsonl`` (one whole JSON line per case, appended and flushed as each
finishes, fsync'ed at the end) keyed by a hash of the case's content and options, so a resumed run
skips what is done and a killed batch loses nothing but the cases in flight.  Runs that resume on one
folder share it: each claims its cases before computing them.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from engsim.util.background import Background

__all__ = ["ResultsFile", "DONE", "process_alive"]


class ResultsFile:
    """``results.jsonl`` in a results folder that one batch owns, or several resumed runs share.

    - The folder is locked (``.batch.lock``): a run without ``resume`` holds
      it exclusively, so a second run on the same folder is refused
      (:class:`~engsim.errors.OptionError`, naming the process that holds it)
      instead of deleting the first one's results; once it holds the lock, a
      run without ``resume`` or ``overwrite`` is refused as well when
      ``results.jsonl`` already holds results (an earlier batch's, also one
      that finished just before this run took the lock):
      :class:`~engsim.errors.InputError` naming the folder and how many it
      holds; ``overwrite`` replaces them, ``resume`` adds to them (the two
      together are an :class:`~engsim.errors.OptionError`); runs with ``resume`` hold
      it shared and split the remaining work between them: each case (or
      chunk of cases) is claimed in ``.claims`` before it runs, under a lock
      on ``results.jsonl``, and skipped by the others (a claim of a process
      that died is void), so no case runs twice.
    - Lines are appended whole under that lock and flushed; on resume every
      intact line is kept wherever a corrupt one sits (corrupt lines are
      skipped), and a line cut by a crash at the end is removed before the
      first append.
    - With ``background`` (and without ``resume``) the appends are written by
      a thread: they reach the file a few chunks after the call returns (a
      killed run loses those, as it loses the cases in flight; a resumed run
      computes them again), and :meth:`refresh`, :meth:`digest` and
      :meth:`close` wait for them.  After a write error nothing more is
      written and every later call raises it.
    - A write error (disk full) is an ``OSError`` naming the file.
    - With ``store=False`` (a run that writes its summary alone) the folder is locked and checked as
      above, and the results of an earlier run removed, but no ``results.jsonl`` is written.
    """

    LOCK = ".batch.lock"
    CLAIMS = ".claims"

    def __init__(self, path, *, resume: bool, background: bool = False, overwrite: bool = False,
                 store: bool = True):
        import fcntl
        from engsim.errors import OptionError
        if resume and overwrite:
            raise OptionError("resume=True and overwrite=True exclude each other: resume=True adds to the results "
                              "in the folder, overwrite=True replaces them")
        self.path = Path(path)
        self.resume = resume
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fcntl = fcntl
        self._lock_fh = open(self.path.parent / self.LOCK, "a+")
        try:
            fcntl.flock(self._lock_fh, (fcntl.LOCK_SH if resume else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock_fh.seek(0)
            holder = self._lock_fh.read().strip() or "?"
            self._lock_fh.close()
            raise OptionError(f"results folder {self.path.parent} is in use by another engsim batch (pid {holder}); "
                              "wait for it, use another results folder, or run both with resume=True to share the "
                              "work") from None
        if not resume and not overwrite:  # under the lock: a run that finished just before this one took it counts
            try:
                held = self._held()
            except BaseException:
                self._lock_fh.close()
                raise
            if held:
                self._lock_fh.close()
                from engsim.errors import InputError
                them = "them" if held != 1 else "it"
                raise InputError(f"the results folder already holds {held} result{'s' if held != 1 else ''} of an "
                                 f"earlier batch (in {self.path.name}), which this run would replace",
                                 path=str(self.path.parent),
                                 hint=f"run with resume=True to add to {them} (the cases already there are skipped), "
                                      f"or with overwrite=True to replace {them}")
        if not resume:
            self._lock_fh.seek(0)
            self._lock_fh.truncate()
        self._lock_fh.write(f"{os.getpid()}\n")
        self._lock_fh.flush()
        self.records = {}
        self._offset = 0
        self._claims = self.path.parent / self.CLAIMS
        if not resume:
            for p in (self.path, self._claims):
                if p.exists():
                    p.unlink()
        self._fh = None
        self._bg = self._digest = None
        if not store:  # the folder locked for a run that writes no per-case results (nor results.jsonl)
            return
        self._fh = self._open(self.path, "ab")
        with self._locked():
            self._tidy_tail()
            self._refresh()
        # a run of its own (the folder locked exclusively, results.jsonl started empty): every line of the
        # file passes through this object, so the digest is kept as the lines are written; with
        # ``background`` the writes (and their hashing) run on a thread beside the formatting
        self._bg = self._digest = None
        if not resume:
            self._digest = [0, hashlib.sha256()]
            if background:
                self._bg = Background()

    def _held(self) -> int:
        """How many results (intact lines) ``results.jsonl`` holds now; 0 without the file."""
        try:
            fh = open(self.path, "rb")
        except FileNotFoundError:
            return 0
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(self.path)) from None
        held = 0
        with fh:
            for line in fh:
                if line.endswith(b"\n"):
                    try:
                        held += "key" in json.loads(line)
                    except (ValueError, TypeError):
                        continue  # a corrupt line is no result
        return held

    def _open(self, path, mode):
        try:
            return open(path, mode)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(path)) from None

    def _locked(self):
        """Context: the exclusive lock on results.jsonl (appends, claims, refreshes)."""
        import contextlib
        fcntl, fh = self._fcntl, self._fh

        @contextlib.contextmanager
        def cm():
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)
        return cm()

    def _tidy_tail(self):
        """Remove a last line cut by a crash (no newline): the next append would glue onto it."""
        size = self.path.stat().st_size
        if not size:
            return
        with open(self.path, "rb") as fh:
            fh.seek(max(0, size - 65536))
            tail = fh.read()
        if tail.endswith(b"\n"):
            return
        cut = tail.rfind(b"\n")
        keep = size - len(tail) + cut + 1 if cut >= 0 else (0 if size <= 65536 else None)
        if keep is None:  # a cut line longer than the window: find its start from the beginning
            with open(self.path, "rb") as fh:
                data = fh.read()
            keep = data.rfind(b"\n") + 1
        os.truncate(self.path, keep)

    def _refresh(self):
        """Read the lines appended since the last read (by this run or another): intact lines only."""
        with open(self.path, "rb") as fh:
            fh.seek(self._offset)
            data = fh.read()
        end = data.rfind(b"\n") + 1
        for line in data[:end].splitlines():
            try:
                rec = json.loads(line)
                key = rec["key"]
            except (ValueError, KeyError, TypeError):
                continue  # a corrupt line: skipped, the lines after it are kept
            self.records[key] = rec
        self._offset += end

    def done(self, key) -> bool:
        return key in self.records

    def pending(self, keys) -> int:
        """How many of ``keys`` are not done but claimed by another live run (still being computed)."""
        if not self.resume:
            return 0
        with self._locked():
            self._refresh()
            taken = self._taken()
        return sum(1 for k in keys if k not in self.records and k in taken)

    def _taken(self) -> set:
        taken = set()
        if self._claims.exists():
            for line in self._claims.read_text().splitlines():
                key, _, pid = line.partition(" ")
                if pid.isdigit() and int(pid) != os.getpid() and process_alive(int(pid)):
                    taken.add(key)
        return taken

    def claim(self, keys) -> list:
        """The keys of ``keys`` this run may compute: not done and not claimed by another live run."""
        keys = list(keys)
        if not self.resume:
            return [k for k in keys if k not in self.records]
        with self._locked():
            self._refresh()
            taken = self._taken()
            mine = [k for k in keys if k not in self.records and k not in taken]
            if mine:
                try:
                    with open(self._claims, "a") as fh:
                        fh.write("".join(f"{k} {os.getpid()}\n" for k in mine))
                except OSError as exc:
                    raise OSError(exc.errno, exc.strerror, str(self._claims)) from None
        return mine

    def append(self, rec: dict):
        self.append_line(rec, json.dumps(rec))

    def append_line(self, rec: dict, line: str):
        """Append the JSON text ``line`` of ``rec`` as one whole line, flushed."""
        self.append_lines([rec], [line])

    def _write(self, data: bytes, lines: int):
        """Append ``data`` (``lines`` whole lines) under the lock, flushed; on the background thread when there
        is one."""
        if self._bg is not None:
            self._bg.submit(lambda: self._write_now(data, lines))
        else:
            self._write_now(data, lines)

    def _write_now(self, data: bytes, lines: int):
        with self._locked():
            try:
                self._fh.write(data)
                self._fh.flush()
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror, str(self.path)) from None
            self._offset = self._fh.tell()
        if self._digest is not None:
            self._digest[0] += lines
            self._digest[1].update(data)

    def _wait(self):
        """Every queued write done (its error raised here)."""
        if self._bg is not None:
            bg, self._bg = self._bg, None
            bg.join()

    def append_text(self, text: str, *, keys, mark: bool = True):
        """Append ``text`` (whole lines, each ending in a newline) of the vectorized cases ``keys``; ``mark``:
        keep them as done (a streamed run, which never asks, keeps nothing per case)."""
        self._write(text.encode(), len(keys))
        if mark:
            for key in keys:
                self.records[key] = DONE

    def append_lines(self, recs, lines, *, keys=None):
        """Append whole lines in one write, then flush (a chunk of finished cases).

        ``recs`` are kept as the records of their keys; or give ``keys`` alone
        (the vectorized path keeps its results in columns: the keys are marked done).
        """
        self._write(("\n".join(lines) + "\n").encode(), len(lines))
        if recs is not None:
            for rec in recs:
                self.records[rec["key"]] = rec
        for key in keys or ():
            self.records[key] = DONE

    def refresh(self):
        """Read what other runs on the folder have appended."""
        self._wait()
        with self._locked():
            self._refresh()

    def digest(self) -> tuple:
        """(lines, sha256) of results.jsonl as it is now: what a summary summarizes."""
        self._wait()
        if self._digest is not None:
            return self._digest[0], self._digest[1].hexdigest()
        h = hashlib.sha256()
        lines = 0
        with open(self.path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
                lines += block.count(b"\n")
        return lines, h.hexdigest()

    def close(self):
        if self._fh is None:  # store=False: the lock alone
            self._lock_fh.close()
            return
        try:
            self._wait()
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(self.path)) from None
        finally:
            self._fh.close()
            self._lock_fh.close()


#: The record of a case whose results live in the vectorized columns of this run.
DONE = "done"


def process_alive(pid: int) -> bool:
    """Whether the process ``pid`` lives (a claim or a temporary file of a dead one is void)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
