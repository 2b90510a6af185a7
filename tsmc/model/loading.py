"""Load a model given as MJCF or as an OpenSim ``.osim`` file (converted on the fly).

Every subcommand's ``--model`` goes through :func:`load_model_any`. :func:`load_model`
compiles an MJCF file and turns MuJoCo's failures into
:class:`tsmc.errors.FileFormatError`. An ``.osim`` file is converted with
:func:`tsmc.osim.convert.convert_osim` and the compiled model is cached by content hash in
the user cache folder, ``$TSMC_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/tsmc``, else
``~/.cache/tsmc``, as MuJoCo's binary model file (``<key>.mjb``, an exact copy of the
compiled ``mjModel``), which loads faster than compiling the converted MJCF again. The
cache key is the SHA-256 of the ``.osim`` bytes, the ``lenient`` flag, the MuJoCo version
(MJB files are tied to it) and the source text of the converter (the files of
:func:`converter_sources`, read once per process), so a changed model or a changed
converter never reuses an old conversion. A cache
folder that cannot be written only disables caching; a damaged entry is converted again and
replaced.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.resources
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import mujoco
import numpy as np

from tsmc.defaults import DEFAULT_MODEL
from tsmc.errors import FileFormatError
from tsmc.io.atomic import atomic_binary, atomic_text

OSIM_SUFFIX = ".osim"

_LINE = re.compile(r"[Ll]ine(?: number=| )(\d+)")
_PACKAGE = Path(__file__).resolve().parent.parent  # tsmc/


def load_model(path: str | Path) -> mujoco.MjModel:
    """Compile the MJCF file ``path``.

    Raises:
        FileFormatError: the file is missing or MuJoCo rejects it; the one-line message
            names the file, the line when MuJoCo reports one, and MuJoCo's reason.
    """
    path = Path(path)
    if not path.exists():
        raise FileFormatError(path, "no such file")
    if not path.is_file():
        raise FileFormatError(path, "not a file")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except (ValueError, mujoco.FatalError) as exc:
        text = str(exc)
        found = _LINE.search(text)
        reason = " ".join(part.strip() for part in text.splitlines() if part.strip())
        if "OpenSimDocument" in text:
            reason += " (this is an OpenSim model: convert it to MJCF first)"
        raise FileFormatError(
            path,
            f"MuJoCo cannot load this MJCF model: {reason}",
            line=int(found.group(1)) if found else None,
        ) from None


def compile_mjcf_text(xml: str, source: str | Path) -> mujoco.MjModel:
    """Compile MJCF text converted from ``source``.

    Raises:
        FileFormatError: MuJoCo rejects the text (a model the converter accepted that
            MuJoCo cannot compile, e.g. a degenerate inertia); the message names
            ``source`` and MuJoCo's reason in one line.
    """
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except (ValueError, mujoco.FatalError) as exc:
        reason = " ".join(part.strip() for part in str(exc).splitlines() if part.strip())
        raise FileFormatError(source, f"MuJoCo cannot compile the converted model: {reason}"
                              ) from None


@contextmanager
def default_model_path() -> Iterator[Path]:
    """Context manager giving a file-system path of the bundled model ``arm26.xml``."""
    resource = importlib.resources.files("tsmc.models").joinpath(DEFAULT_MODEL)
    with importlib.resources.as_file(resource) as path:
        yield Path(path)


def load_default_model() -> mujoco.MjModel:
    """Compile the bundled model ``tsmc/models/arm26.xml``."""
    with default_model_path() as path:
        return load_model(path)


def cache_dir() -> Path:
    """Folder of cached conversions (see the module docstring)."""
    explicit = os.environ.get("TSMC_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "tsmc"


def _module_file(module: str) -> Path | None:
    """The source file of the tsmc module ``module`` (a package's ``__init__.py``)."""
    base = _PACKAGE.joinpath(*module.split(".")[1:])
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


_IMPORT = re.compile(r"^[ \t]*(?:from[ \t]+(tsmc[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)"
                     r"|import[ \t]+(tsmc[\w.]*))", re.MULTILINE)


def converter_sources() -> tuple[Path, ...]:
    """Source files of :mod:`tsmc.osim.convert` and of every tsmc module it imports,
    directly or through others (with their packages' ``__init__.py``), sorted. The
    absolute ``import tsmc…`` and ``from tsmc… import …`` statements are read from the
    source text, not executed, at module level and inside functions alike."""
    found: dict[str, Path] = {}
    pending = ["tsmc.osim.convert"]
    while pending:
        module = pending.pop()
        path = _module_file(module)
        if module in found or path is None:
            continue
        found[module] = path
        parts = module.split(".")
        pending += [".".join(parts[:k]) for k in range(1, len(parts))]  # parent packages
        for base, names, plain in _IMPORT.findall(path.read_text()):
            if plain:
                pending.append(plain)
                continue
            pending.append(base)  # and ``from package import module``:
            pending += [f"{base}.{n}" for n in re.findall(r"\w+", names.split("#")[0])]
    return tuple(sorted(found.values()))


@functools.cache
def _converter_fingerprint() -> bytes:
    """SHA-256 over the path and bytes of each of :func:`converter_sources`."""
    digest = hashlib.sha256()
    for source in converter_sources():
        digest.update(source.relative_to(_PACKAGE).as_posix().encode())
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

    This is the one place where a model given as ``.osim`` is converted: the converter
    (:func:`tsmc.osim.convert.convert_osim`) is imported here when a conversion is needed,
    so loading an MJCF model never imports it.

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
            return _read_binary(cached)
        except (ValueError, mujoco.FatalError, OSError):
            pass  # a damaged cache entry: convert again and replace it
    try:
        model = compile_mjcf_text(_convert(path, raw, lenient), path)
    except FileFormatError:  # a damaged cached conversion: convert again and replace it
        model = compile_mjcf_text(_convert(path, raw, lenient, fresh=True), path)
    with contextlib.suppress(OSError, ValueError):  # caching is an optimisation: a cache
        _save_binary(model, cached)  # folder that cannot be written is not an error
    return model


def load_mjcf_text(path: str | Path, *, lenient: bool = False) -> str:
    """The MJCF text of ``path``: the file itself, or an ``.osim``'s conversion (cached as
    ``<key>.xml`` beside the compiled model, so the converter runs once per model).

    Raises:
        FileFormatError: The file is missing or unreadable, or the ``.osim`` cannot be
            converted.
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(path, "no such file" if not path.exists() else "not a file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(path, f"cannot read the file: {exc.strerror or exc}") from None
    if path.suffix.lower() != OSIM_SUFFIX:
        return raw.decode("utf-8")
    return _convert(path, raw, lenient)


def _convert(path: Path, raw: bytes, lenient: bool, *, fresh: bool = False) -> str:
    """The converted MJCF of an ``.osim`` (``raw``: its bytes), from the cache when there
    (unless ``fresh``: then converted, and the cache entry replaced)."""
    cached = cache_dir() / f"{_cache_key(raw, lenient)}.xml"
    if cached.is_file() and not fresh:
        with contextlib.suppress(OSError, UnicodeDecodeError):
            return cached.read_text(encoding="utf-8")
    from tsmc.osim.convert import convert_osim  # the one place a .osim model is converted

    xml, _ = convert_osim(path, lenient=lenient)
    with contextlib.suppress(OSError, ValueError), atomic_text(cached) as handle:
        handle.write(xml)
    return xml


def _read_binary(path: Path) -> mujoco.MjModel:
    """The model of a ``.mjb`` file. MuJoCo's warning about a damaged file (which it would
    otherwise print and append to ``MUJOCO_LOG.TXT`` in the working directory) is kept
    from the terminal and the folder: the caller replaces such an entry.

    Raises:
        ValueError: MuJoCo cannot read the file.
    """
    previous = mujoco.get_mju_user_warning()
    warnings: list[str] = []
    mujoco.set_mju_user_warning(warnings.append)
    try:
        return mujoco.MjModel.from_binary_path(str(path))
    finally:
        mujoco.set_mju_user_warning(previous)


def _save_binary(model: mujoco.MjModel, path: Path) -> None:
    """Write ``model`` as an MJB file atomically."""
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    with atomic_binary(path) as handle:
        handle.write(buffer.tobytes())
