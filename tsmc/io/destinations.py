"""Output destinations checked before any work: a folder to write into, a file to replace.

The writers (:func:`tsmc.io.atomic.atomic_text` and those built on it) create missing
folders and replace files by renaming a file staged in a hidden folder beside them
(:func:`tsmc.io.atomic.output_set`), so a destination is usable when its folder exists,
or can be created, and accepts a new file. These checks
create nothing: a probe file is created and removed in the deepest existing folder.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path

from tsmc.errors import InputError


def check_output_folder(path: str | Path, *, option: str) -> Path:
    """Check that files can be written into the folder ``path`` (existing or not).

    Args:
        path: Output folder; a missing one is fine when it can be created.
        option: How the user named it, e.g. ``'-o/--outdir'``, quoted in the message.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        InputError: ``path`` or one of its parents is a file, or the folder cannot be
            created or written (read-only, ``/proc``, no permission).
    """
    _check_folder(Path(path), path, option)
    return Path(path)


def check_output_file(path: str | Path, *, option: str) -> Path:
    """Check that the file ``path`` can be written (created, or replaced if it exists).

    Raises:
        InputError: ``path`` is a folder, or its folder is unusable
            (:func:`check_output_folder`).
    """
    target = Path(path)
    if _kind(target, path, option) == "dir":
        raise InputError(f"{path}: is a folder, not a file ({option})")
    _check_folder(target.parent, path, option)
    return target


def _check_folder(folder: Path, path: str | Path, option: str) -> None:
    """Check ``folder`` (``path`` itself or the folder of the file ``path``)."""
    for candidate in (folder, *folder.parents):
        kind = _kind(candidate, path, option)
        if kind == "file":
            what = "is a file" if candidate == Path(path) else f"{candidate} is a file"
            raise InputError(f"{path}: {what}, not a folder ({option})")
        if kind == "dir":
            _probe(candidate, path, option, missing=candidate != folder)
            return


def _kind(candidate: Path, path: str | Path, option: str) -> str | None:
    """``'dir'``, ``'file'`` (anything else that exists) or ``None`` (missing)."""
    try:
        mode = candidate.stat().st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        raise InputError(f"{path}: cannot reach {candidate} ({exc.strerror}) ({option})"
                         ) from None
    return "dir" if stat.S_ISDIR(mode) else "file"


def _probe(folder: Path, path: str | Path, option: str, *, missing: bool) -> None:
    """Create and remove a file in ``folder``: the only reliable test (root, read-only
    mounts, pseudo-filesystems such as ``/proc``)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".tsmc-probe-", dir=folder)
    except OSError as exc:
        reason = "" if exc.errno == errno.ENOENT else f" ({exc.strerror})"
        where = "cannot create folders in" if missing else "cannot write in"
        raise InputError(f"{path}: {where} {folder}{reason} ({option})") from None
    os.close(fd)
    os.unlink(probe)
