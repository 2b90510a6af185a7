"""Atomic output: a command's files appear all complete, or none of them does.

:func:`output_set` opens a transaction. Every writer built on :func:`atomic_text` or
:func:`atomic_binary` inside it writes into a hidden staging folder (``.tsmc-stage-*``)
inside the destination folder, on the same filesystem. When the ``with`` block ends
without an exception, :meth:`OutputSet.publish` moves the files into place one by one with
:func:`os.replace`, in the order they were written; a file it replaces is first linked (or
copied) into the staging folder. An exception while writing or publishing, including
``KeyboardInterrupt`` and the CLI's SIGTERM exception, restores the previous state: files
that did not exist are removed, replaced files are put back, folders the set created are
removed, and the staging folders always go. SIGINT and SIGTERM arriving while a staging
folder is made or removed, or while files are published or put back, are held until that
step ends (in the main thread), so that they cannot leave a folder unrecorded or cut a
rollback short; then the set is rolled back and the signal delivered.

A writer used outside any :func:`output_set` is its own one-file set. Sets nest: an inner
:func:`output_set` joins the outer one, which publishes everything at its end.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from contextvars import ContextVar
from pathlib import Path
from typing import BinaryIO, TextIO

__all__ = ["OutputSet", "atomic_binary", "atomic_text", "output_set"]

STAGING_PREFIX = ".tsmc-stage-"
"""Name prefix of the hidden staging folders."""

_CURRENT: ContextVar[OutputSet | None] = ContextVar("tsmc_output_set", default=None)
_HELD_SIGNALS = tuple(
    s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s
)


class OutputSet:
    """The files of one transaction: staged by :meth:`stage`, then :meth:`publish`-ed or
    :meth:`discard`-ed. Use it through :func:`output_set`."""

    def __init__(self) -> None:
        self._staged: dict[Path, Path] = {}  # target -> staged file, in write order
        self._staging: dict[Path, Path] = {}  # destination folder -> its staging folder
        self._created: list[Path] = []  # folders made for the outputs, parents first

    def stage(self, target: str | Path) -> Path:
        """The staging path to write ``target`` to (its folder is created if missing)."""
        target = Path(os.path.abspath(target))
        folder = target.parent
        if folder not in self._staging:
            with _signals_held():  # a folder made is a folder recorded, for discard
                missing = [p for p in (folder, *folder.parents) if not p.exists()]
                for path in reversed(missing):
                    with contextlib.suppress(FileExistsError):
                        path.mkdir()
                        self._created.append(path)
                staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=folder))
                self._staging[folder] = staging
                (staging / "new").mkdir()
                (staging / "old").mkdir()
        staged = self._staging[folder] / "new" / target.name
        self._staged.pop(target, None)  # written again: publish in the new order
        self._staged[target] = staged
        return staged

    def publish(self) -> None:
        """Move every staged file into place; on any failure put everything back."""
        done: list[tuple[Path, Path | None]] = []  # (target, backup of the old file)
        try:
            with _signals_held() as held:
                try:
                    for target, staged in self._staged.items():
                        if held:
                            break
                        backup = _backup(target, self._staging[target.parent] / "old")
                        done.append((target, backup))
                        os.replace(staged, target)
                    if held:
                        _roll_back(done)
                    else:
                        self._created.clear()  # published: the new folders stay
                except BaseException:
                    _roll_back(done)
                    raise
        finally:
            self.discard()

    def unstage(self, target: str | Path) -> None:
        """Forget ``target`` (its writer failed); its staged file is not published."""
        self._staged.pop(Path(os.path.abspath(target)), None)

    def discard(self) -> None:
        """Remove the staging folders and the folders created for the outputs (if empty)."""
        with _signals_held():  # a signal cannot leave half a staging folder behind
            for staging in self._staging.values():
                shutil.rmtree(staging, ignore_errors=True)
            self._staging.clear()
            self._staged.clear()
            for path in reversed(self._created):
                with contextlib.suppress(OSError):
                    path.rmdir()
            self._created.clear()


@contextlib.contextmanager
def output_set() -> Iterator[OutputSet]:
    """A transaction over every file written inside the block (see the module docstring).

    Inside an enclosing :func:`output_set`, yields that one and publishes nothing.
    """
    outer = _CURRENT.get()
    if outer is not None:
        yield outer
        return
    outputs = OutputSet()
    token = _CURRENT.set(outputs)
    try:
        yield outputs
    except BaseException:
        outputs.discard()
        raise
    finally:
        _CURRENT.reset(token)
    outputs.publish()


@contextlib.contextmanager
def atomic_text(path: str | Path, *, newline: str = "\n") -> Iterator[TextIO]:
    """Open ``path`` for writing text so that it appears complete or not at all.

    The content goes to the staging folder of the current :func:`output_set` (or of a
    one-file set) and replaces ``path`` when the set is published.
    """
    with _atomic(path, mode="w", encoding="utf-8", newline=newline) as handle:
        yield handle


@contextlib.contextmanager
def atomic_binary(path: str | Path) -> Iterator[BinaryIO]:
    """Open ``path`` for writing bytes, atomically (see :func:`atomic_text`)."""
    with _atomic(path, mode="wb") as handle:
        yield handle


@contextlib.contextmanager
def _atomic(path: str | Path, **open_args) -> Iterator:
    with output_set() as outputs:
        staged = outputs.stage(path)
        try:
            with open(staged, **open_args) as handle:
                yield handle
        except BaseException:
            outputs.unstage(path)
            raise


def _backup(target: Path, folder: Path) -> Path | None:
    """Keep the file ``target`` will replace in ``folder``; ``None`` if there is none."""
    if not os.path.lexists(target):
        return None
    backup = folder / target.name
    try:
        os.link(target, backup)
    except OSError:  # no hard links here (some network or FAT filesystems)
        shutil.copy2(target, backup, follow_symlinks=False)
    return backup


def _roll_back(done: list[tuple[Path, Path | None]]) -> None:
    """Put back what :meth:`OutputSet.publish` replaced, last first."""
    for target, backup in reversed(done):
        with contextlib.suppress(OSError):
            if backup is None:
                target.unlink(missing_ok=True)
            else:
                os.replace(backup, target)


@contextlib.contextmanager
def _signals_held() -> Iterator[list[int]]:
    """Hold SIGINT and SIGTERM while the block runs; yields the list of those received.

    The previous handlers come back at the end and each signal held is delivered to them.
    Outside the main thread (where handlers cannot change) nothing is held.
    """
    held: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    previous = {s: signal.signal(s, lambda signum, frame: held.append(signum))
                for s in _HELD_SIGNALS}
    try:
        yield held
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        for s in dict.fromkeys(held):
            signal.raise_signal(s)
