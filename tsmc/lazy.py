"""Module attributes loaded on first access (PEP 562), so that importing a package loads
only what its caller uses."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_getattr(namespace: dict[str, Any], table: Mapping[str, str]
                 ) -> Callable[[str], Any]:
    """A module ``__getattr__`` that loads the public name ``name`` from ``table[name]``
    (``"module:attribute"``) and caches it in ``namespace`` (the module's ``globals()``).

    Raises (from the returned function):
        AttributeError: ``name`` is not in ``table``.
    """

    def __getattr__(name: str) -> Any:
        try:
            target = table[name]
        except KeyError:
            raise AttributeError(
                f"module '{namespace['__name__']}' has no attribute '{name}'") from None
        module_name, _, attribute = target.partition(":")
        value = getattr(importlib.import_module(module_name), attribute)
        namespace[name] = value
        return value

    return __getattr__
