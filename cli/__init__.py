"""Command-line front end of tsmc (installed as ``tsmc.cli``).

Importing it makes an interrupt that escapes :func:`tsmc.cli.main.main` (one arriving while
its modules load, or at its first line) print ``tsmc: interrupted`` instead of a traceback;
other uncaught exceptions go to the previous ``sys.excepthook``.
"""

import sys


def _quiet_interrupt(kind, value, tb, _previous=sys.excepthook) -> None:
    if issubclass(kind, KeyboardInterrupt):
        print("tsmc: interrupted", file=sys.stderr)
    else:
        _previous(kind, value, tb)


sys.excepthook = _quiet_interrupt
