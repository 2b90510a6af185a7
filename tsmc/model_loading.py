"""Load a model given as MJCF or as an OpenSim ``.osim`` file (converted on the fly).

Every subcommand's ``--model`` goes through :func:`load_model_any`. An ``.osim`` file is
converted with :func:`tsmc.osim.convert.convert_osim` and the compiled model is cached by content
hash in the user cache folder, ``$TSMC_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/tsmc``,
else ``~/.cache/tsmc``, as MuJoCo's binary model file (``<key>.mjb``, an exact copy of the
compiled ``mjModel``): loading it takes about 0.6 ms for gait2354, compiling the converted
MJCF again about 4.5 ms. The cache key is the SHA-256 of the ``.osim`` bytes, the
``lenient`` flag, the MuJoCo version (MJB files are tied to it) and the source text of the
converter (:mod:`tsmc.osim`, read once per process), so a changed model or a changed
converter never reuses an old conversion. A cache folder that cannot be written only
disables caching; a damaged entry is converted again and replaced.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
from pathlib import Path

import mujoco
import numpy as np

from tsmc.errors import FileFormatError
from tsmc.io._atomic import atomic_binary
from tsmc.model_summary import load_model

OSIM_SUFFIX = ".osim"


def cache_dir() -> Path:
    """Folder of cached conversions (see the module docstring)."""
    explicit = os.environ.get("TSMC_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "tsmc"


@functools.cache
def _converter_fingerprint() -> bytes:
    import tsmc.osim as package

    digest = hashlib.sha256()
    for source in sorted(Path(package.__file__).parent.glob("*.py")):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    return digest.digest()


def _cache_key(raw: bytes, lenient: bool) -> str:
    digest = hashlib.sha256()
    digest.update(raw)
    digest.update(b"lenient" if lenient else b"strict")
    digest.update(mujoco.__version__.encode())
    digest.update(_converter_fingerprint())
    return digest.hexdigest()


def load_model_any(path: str | Path, *, lenient: bool = False) -> mujoco.MjModel:
    """Compile ``path``: MJCF directly, ``.osim`` (any case) through the converter.

    Args:
        path: An MJCF file or an OpenSim model.
        lenient: For ``.osim``: drop unsupported constraints instead of failing.

    Raises:
        FileFormatError: The file is missing or unreadable, MuJoCo rejects the MJCF, or the
            ``.osim`` cannot be converted.
    """
    path = Path(path)
    if path.suffix.lower() != OSIM_SUFFIX:
        return load_model(path)
    if not path.is_file():
        raise FileFormatError(path, "no such file" if not path.exists() else "not a file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(path, f"cannot read the file: {exc.strerror or exc}") from None
    cached = cache_dir() / f"{_cache_key(raw, lenient)}.mjb"
    if cached.is_file():
        try:
            return mujoco.MjModel.from_binary_path(str(cached))
        except (ValueError, mujoco.FatalError, OSError):
            pass  # a damaged cache entry: convert again and replace it
    from tsmc.osim.convert import convert_osim

    xml, _ = convert_osim(path, lenient=lenient)
    model = mujoco.MjModel.from_xml_string(xml)
    with contextlib.suppress(OSError, ValueError):  # caching is an optimisation: a cache
        _save_binary(model, cached)  # folder that cannot be written is not an error
    return model


def _save_binary(model: mujoco.MjModel, path: Path) -> None:
    """Write ``model`` as an MJB file atomically."""
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    with atomic_binary(path) as handle:
        handle.write(buffer.tobytes())
