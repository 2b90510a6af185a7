"""A pool of local worker processes (``python -m tsmc.batch.worker``) that survives their
deaths.

:func:`run_local` starts up to ``jobs`` workers, each with one math-library thread
(:data:`tsmc.batch.worker.THREAD_VARIABLES`), gives each one task at a time through its
stdin and reads the task's rows from its stdout. A worker that dies (a crash, the
out-of-memory killer) fails only the task it held, with the signal or exit code and the
end of its stderr as the reason; a new worker takes its place. When the pool ends, by
finishing or by an exception (``KeyboardInterrupt``, SIGTERM's), it closes the workers'
stdin, so that each rolls back a step it is writing and exits, and waits for them.
"""

from __future__ import annotations

import contextlib
import json
import os
import selectors
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from typing import IO, Any

from tsmc.batch.worker import THREAD_VARIABLES

Rows = list[dict[str, Any]]
_STOP_WAIT_S = 30.0


class _Worker:
    """One worker process and the task it holds."""

    def __init__(self) -> None:
        env = dict(os.environ, MUJOCO_GL="disable", PYTHONUNBUFFERED="1")
        env.update(dict.fromkeys(THREAD_VARIABLES, "1"))
        self.stderr: IO[bytes] = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tsmc.batch.worker"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self.stderr, env=env, text=True, bufsize=1)
        self.task: int | None = None

    def send(self, index: int, task: dict) -> None:
        self.task = index
        assert self.process.stdin is not None
        with contextlib.suppress(BrokenPipeError):  # it died: its stdout tells
            self.process.stdin.write(json.dumps(task) + "\n")
            self.process.stdin.flush()

    def death(self) -> str:
        """Why the worker ended: its signal or exit code and the end of its stderr."""
        code = self.process.wait()
        if code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            how = f"killed by {name}" + (" (out of memory?)" if -code == signal.SIGKILL else "")
        else:
            how = f"exit code {code}"
        self.stderr.seek(0)
        tail = " ".join(self.stderr.read().decode(errors="replace").split()[-30:])
        return f"worker died: {how}" + (f"; stderr: {tail}" if tail else "")

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            assert self.process.stdin is not None
            self.process.stdin.close()

    def wait(self) -> None:
        try:
            self.process.wait(timeout=_STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.stderr.close()
        if self.process.stdout is not None:
            self.process.stdout.close()


def run_local(tasks: Sequence[dict], *, jobs: int, failed: Callable[[int, str], Rows],
              order: Sequence[int] | None = None) -> Iterator[tuple[int, Rows]]:
    """Run ``tasks`` on ``jobs`` local workers; yields ``(index, rows)`` as each ends.

    ``failed(index, reason)`` gives the rows of a task whose worker died; ``order`` is the
    order in which the tasks are handed out (default: theirs).
    """
    pending = list(range(len(tasks)) if order is None else order)[::-1]
    workers: list[_Worker] = []
    selector = selectors.DefaultSelector()

    def start() -> None:
        worker = _Worker()
        workers.append(worker)
        index = pending.pop()
        worker.send(index, tasks[index])
        selector.register(worker.process.stdout, selectors.EVENT_READ, worker)

    try:
        for _ in range(min(jobs, len(tasks))):
            start()
        while selector.get_map():
            for key, _ in selector.select():
                worker = key.data
                index = worker.task
                line = worker.process.stdout.readline()
                try:
                    rows = json.loads(line) if line else None
                except ValueError:
                    rows = None
                if rows is None:  # the worker died with its task
                    selector.unregister(worker.process.stdout)
                    reason = worker.death()
                    worker.wait()
                    workers.remove(worker)
                    if pending:
                        start()
                    yield index, failed(index, reason)
                    continue
                if pending:
                    following = pending.pop()
                    worker.send(following, tasks[following])
                else:
                    selector.unregister(worker.process.stdout)
                    worker.stop()
                yield index, rows
    finally:
        selector.close()
        for worker in workers:
            worker.stop()
        for worker in workers:
            worker.wait()
