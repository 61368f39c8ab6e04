"""A background worker thread for file writing (private; shared by batch and render).

Writing files, hashing and encoding (Parquet, video frames piped to ffmpeg) mostly run without the
GIL: done on one thread beside the main thread's formatting or rendering they overlap with it.
"""

from __future__ import annotations

__all__ = ["Background"]


class Background:
    """One thread running submitted jobs in order (file writes, hashing, Parquet encoding, frames to
    ffmpeg: mostly without the GIL, beside the main thread's work).  The first error is raised by every later
    :meth:`submit` and by :meth:`join`, and every job after it is dropped: a file written by these jobs
    holds a prefix of what was submitted (then, after a write error, possibly a cut last line)."""

    def __init__(self, depth: int = 4):
        import queue
        self._queue = queue.Queue(depth)  # bounded: the producer waits rather than piling up work
        self.error = None  # the first error, kept: nothing runs after it
        self._thread = None  # started by the first job

    def _run(self):
        while True:
            job = self._queue.get()
            if job is None:
                return
            if self.error is None:
                try:
                    job()
                except BaseException as exc:  # raised in the submitting thread
                    self.error = exc

    def _raise(self):
        if self.error is not None:
            raise self.error

    def submit(self, job):
        self._raise()
        if self._thread is None:
            import threading
            self._thread = threading.Thread(target=self._run, daemon=True)
            self._thread.start()
        self._queue.put(job)

    def join(self):
        """Wait for every job; raise the first error."""
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None  # a later job starts a new thread
        self._raise()
