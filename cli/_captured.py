"""Warnings of numpy, scipy and MuJoCo captured while a command runs, reported in one line
each by tsmc instead of reaching the terminal raw (or, for MuJoCo, ``MUJOCO_LOG.TXT`` in
the working directory)."""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections import Counter
from collections.abc import Iterator


@contextlib.contextmanager
def captured_warnings() -> Iterator[Counter[str]]:
    """Collect Python warnings and MuJoCo's user warnings inside the block.

    Yields:
        A counter of the one-line warning texts, filled as they are raised.
    """
    import mujoco

    seen: Counter[str] = Counter()

    def mujoco_warning(text: str) -> None:
        seen["MuJoCo: " + " ".join(str(text).split())] += 1

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(mujoco_warning)
    try:
        # the filters in force stay (what a library silences stays silent); what would
        # have been printed is recorded instead
        with warnings.catch_warnings(record=True) as caught:
            try:
                yield seen
            finally:
                for item in caught:
                    seen[f"{item.category.__name__}: {' '.join(str(item.message).split())}"] += 1
    finally:
        mujoco.set_mju_user_warning(previous)


def report_warnings(seen: Counter[str]) -> None:
    """Print each distinct warning once to stderr as ``tsmc: warning: … (×n)``."""
    for text, count in seen.items():
        times = f" (x{count})" if count > 1 else ""
        print(f"tsmc: warning: {text}{times}", file=sys.stderr)
