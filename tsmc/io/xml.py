"""Safe reading of XML files with element line numbers and typed property look-ups.

Files are parsed with the standard library's expat, never expanding entities: a document
with a ``DOCTYPE`` (and so any ``ENTITY`` declaration) is rejected. Every element keeps the
line it starts on and its parent, so that errors name the file, the line and an element
path such as ``ForceSet/objects/PointActuator[@name='FX']/point``.

Older OpenSim layouts (OpenSim 2.x type names such as ``rdCMC_Joint``, the ``<Force>`` and
``<GeneralizedForce>`` entries of an unversioned ``<ActuatorSet>``) are renamed to OpenSim
4.6's when the file is loaded (:func:`tsmc.io.legacy.modernise`), so every reader sees one
set of names; messages still name the elements as the file writes them.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from xml.parsers import expat

from tsmc.errors import FileFormatError
from tsmc.io.legacy import UNVERSIONED, modernise, old_names

#: Texts that OpenSim uses for "no value".
UNASSIGNED = ("", "unassigned")


#: Version of an ``OpenSimDocument`` without a ``Version`` attribute: read as written.
CURRENT = 10**9


class XmlDocument:
    """A parsed XML file that remembers each element's line and parent, for errors.

    Attributes:
        version: The document's OpenSim version (``Version`` of ``<OpenSimDocument>``,
            :data:`~tsmc.io.legacy.UNVERSIONED` without it, :data:`CURRENT` when the
            attribute is absent).
        originals: ``{element: tag as written}`` of the elements renamed or added on load.
        consulted: ``(element, tag)`` of every property a reader has looked up.
    """

    def __init__(
        self,
        path: Path,
        root: ET.Element,
        lines: dict[ET.Element, int],
        parents: dict[ET.Element, ET.Element],
    ) -> None:
        self.path = path
        self.root = root
        self.lines = lines
        self.parents = parents
        self.consulted: set[tuple[ET.Element, str]] = set()
        self.version = self._version()
        top = root.find("*") if root.tag == "OpenSimDocument" else root
        self.originals = {} if top is None else modernise(top, parents, self.version)

    @classmethod
    def load(cls, path: str | Path) -> XmlDocument:
        """Parse ``path`` (see :func:`parse_xml`) and bring old names up to date."""
        path = Path(path)
        root, lines, parents = parse_xml(path)
        return cls(path, root, lines, parents)

    def _version(self) -> int:
        if self.root.tag != "OpenSimDocument":
            return UNVERSIONED
        raw = self.root.get("Version")
        if raw is None:
            return CURRENT
        try:
            return int(raw.strip())
        except ValueError:
            raise FileFormatError(
                self.path, f"OpenSimDocument: Version '{raw}' is not an integer such as "
                "30000 (OpenSim 3.0) or 40000 (OpenSim 4.0)", line=self.lines.get(self.root)
            ) from None

    def where(self, element: ET.Element) -> str:
        """Element path such as ``ForceSet/objects/PointActuator[@name='FX']/point``, with
        the tags the file writes."""
        parts = []
        node: ET.Element | None = element
        while node is not None:
            tag = self.originals.get(node, node.tag)
            name = node.get("name")
            parts.append(tag if name is None else f"{tag}[@name='{name}']")
            node = self.parents.get(node)
        return "/".join(reversed(parts))

    def error(self, element: ET.Element | None, message: str) -> FileFormatError:
        if element is None:
            return FileFormatError(self.path, message)
        return FileFormatError(
            self.path, f"{self.where(element)}: {message}", line=self.lines.get(element)
        )

    def tool(self, tag: str) -> ET.Element:
        """The document's ``tag`` element: the root, or a child of ``OpenSimDocument``."""
        if self.root.tag == tag:
            return self.root
        if self.root.tag == "OpenSimDocument":
            found = self.root.find(tag)
            if found is not None:
                return found
        older = "".join(f" or <{name}>" for name in old_names(tag))
        raise self.error(
            self.root, f"expected a <{tag}>{older} element (as the root or inside "
            "<OpenSimDocument>)"
        )

    def follow_file(self, element: ET.Element, tag: str) -> tuple[XmlDocument, ET.Element]:
        """``element`` itself, or the ``tag`` element of the file its ``file`` attribute names."""
        reference = element.get("file", "").strip()
        if reference.lower() in UNASSIGNED:
            return self, element
        other = XmlDocument.load(self.resolve(reference))
        return other, other.tool(tag)

    def objects(
        self, set_element: ET.Element, tags: tuple[str, ...]
    ) -> list[tuple[ET.Element, ET.Element | None]]:
        """Objects of an OpenSim set with one of ``tags``, each with its ``<defaults>`` twin."""
        defaults: dict[str, ET.Element] = {}
        default_block = set_element.find("defaults")
        if default_block is not None:
            for element in default_block:
                defaults.setdefault(element.tag, element)
        block = set_element.find("objects")
        if block is None:
            return []
        return [(e, defaults.get(e.tag)) for e in block if e.tag in tags]

    def name(self, element: ET.Element) -> str:
        name = (element.get("name") or "").strip()
        if not name:
            raise self.error(element, f"<{element.tag}> has no name attribute")
        return name

    def child(
        self, element: ET.Element, tag: str, defaults: ET.Element | None = None
    ) -> ET.Element | None:
        """``element``'s ``tag`` child, else its ``defaults`` twin's; the look-up is noted
        (:meth:`unread`)."""
        self.consulted.add((element, tag))
        found = element.find(tag)
        if found is None and defaults is not None:
            found = defaults.find(tag)
        return found

    def text(
        self,
        element: ET.Element,
        tag: str,
        defaults: ET.Element | None = None,
        *,
        required: bool = False,
    ) -> str:
        """Stripped text of a property; ``""`` when absent or ``Unassigned``."""
        found = self.child(element, tag, defaults)
        text = "" if found is None else (found.text or "").strip()
        if text.lower() in UNASSIGNED:
            text = ""
        if required and not text:
            raise self.error(
                element if found is None else found,
                f"<{tag}> is required" + ("" if found is None else " and must not be empty"),
            )
        return text

    def _values(
        self,
        element: ET.Element,
        tag: str,
        defaults: ET.Element | None,
        count: tuple[int, int],
        convert: Callable[[str], object],
        kind: str,
    ) -> tuple | None:
        found = self.child(element, tag, defaults)
        if found is None:
            return None
        words = (found.text or "").split()
        low, high = count
        if not low <= len(words) <= high:
            wanted = str(low) if low == high else f"{low} to {high}"
            raise self.error(found, f"expected {wanted} {kind} values, got {len(words)}")
        try:
            return tuple(convert(word) for word in words)
        except ValueError:
            raise self.error(
                found, f"expected {kind} values, got '{(found.text or '').strip()}'"
            ) from None

    def floats(
        self,
        element: ET.Element,
        tag: str,
        defaults: ET.Element | None = None,
        *,
        count: tuple[int, int],
        finite: bool = True,
    ) -> tuple[float, ...] | None:
        """Whitespace-separated numbers (``None`` when absent); NaN is always rejected."""
        values = self._values(element, tag, defaults, count, float, "numeric")
        if values is not None:
            for value in values:
                if math.isnan(value) or (finite and math.isinf(value)):
                    raise self.error(
                        self.child(element, tag, defaults),
                        f"expected {'finite ' if finite else ''}numbers, got {value}",
                    )
        return values

    def number(
        self,
        element: ET.Element,
        tag: str,
        defaults: ET.Element | None = None,
        *,
        default: float | None = None,
        required: bool = False,
        finite: bool = True,
        positive: bool = False,
        nonnegative: bool = False,
    ) -> float:
        values = self.floats(element, tag, defaults, count=(1, 1), finite=finite)
        if values is None:
            if required or default is None:
                raise self.error(element, f"<{tag}> is required")
            return default
        value = values[0]
        if (positive and not value > 0) or (nonnegative and not value >= 0):
            raise self.error(
                self.child(element, tag, defaults),
                f"must be {'positive' if positive else 'non-negative'}, got {value}",
            )
        return value

    def vector(
        self,
        element: ET.Element,
        tag: str,
        defaults: ET.Element | None,
        *,
        default: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        values = self.floats(element, tag, defaults, count=(3, 3))
        return default if values is None else (values[0], values[1], values[2])

    def booleans(
        self,
        element: ET.Element,
        tag: str,
        defaults: ET.Element | None = None,
        *,
        count: tuple[int, int],
    ) -> tuple[bool, ...] | None:
        return self._values(element, tag, defaults, count, _to_bool, "true/false")

    def boolean(
        self,
        element: ET.Element,
        tag: str,
        defaults: ET.Element | None = None,
        *,
        default: bool,
    ) -> bool:
        values = self.booleans(element, tag, defaults, count=(1, 1))
        return default if values is None else values[0]

    def unread(self, element: ET.Element, *, used: tuple[str, ...] = ()) -> tuple[str, ...]:
        """Tags of ``element``'s children that hold a value (text other than empty or
        ``Unassigned``, in them or below them) and that no reader has looked up with
        :meth:`child` (or the typed look-ups built on it), nor are among ``used``; in
        file order, each once."""
        names: list[str] = []
        for node in element:
            tag = node.tag
            if (element, tag) in self.consulted or tag in used or tag in names:
                continue
            if _has_value(node):
                names.append(tag)
        return tuple(names)

    def resolve(self, raw: str) -> Path:
        """``raw`` relative to the setup file's folder (backslashes read as separators).

        Raises:
            FileFormatError: ``raw`` cannot name a file: a NUL character, or a part longer
                than 255 bytes (the limit of common file systems).
        """
        relative = PurePosixPath(raw.replace("\\", "/"))
        if "\0" in raw or any(len(part.encode("utf-8", "surrogateescape")) > 255
                              for part in relative.parts):
            raise FileFormatError(self.path, f"{raw[:60]!r}… cannot name a file (a NUL "
                                  "character or a name longer than 255 bytes)")
        return self.path.parent / Path(relative)

    def resolve_optional(self, raw: str) -> Path | None:
        return None if not raw else self.resolve(raw)


def _has_value(element: ET.Element) -> bool:
    """Whether ``element`` or an element below it has text other than empty or Unassigned."""
    return any((node.text or "").strip().lower() not in UNASSIGNED for node in element.iter())


def _to_bool(word: str) -> bool:
    lowered = word.lower()
    if lowered not in ("true", "false"):
        raise ValueError(word)
    return lowered == "true"


def parse_xml(
    path: Path,
) -> tuple[ET.Element, dict[ET.Element, int], dict[ET.Element, ET.Element]]:
    """Parse an XML file safely, keeping each element's start line and parent.

    Returns:
        ``(root, lines, parents)``: the root element, the 1-based start line of every
        element and the parent of every element but the root.

    Raises:
        FileFormatError: The file cannot be read, is empty or not well-formed XML, or has
            a DOCTYPE or ENTITY declaration (entities are never expanded).
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(path, f"cannot read the file: {exc.strerror or exc}") from None
    if not raw.strip():
        raise FileFormatError(path, "the file is empty", line=1)
    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    parser.buffer_text = True
    builder = ET.TreeBuilder()
    lines: dict[ET.Element, int] = {}
    parents: dict[ET.Element, ET.Element] = {}
    stack: list[ET.Element] = []

    def start(tag: str, attributes: dict[str, str]) -> None:
        element = builder.start(tag, attributes)
        lines[element] = parser.CurrentLineNumber
        if stack:
            parents[element] = stack[-1]
        stack.append(element)

    def end(tag: str) -> None:
        builder.end(tag)
        stack.pop()

    def forbidden(*_: object) -> None:
        raise FileFormatError(
            path,
            "DOCTYPE and ENTITY declarations are not accepted",
            line=parser.CurrentLineNumber,
            column=parser.CurrentColumnNumber + 1,
        )

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = builder.data
    parser.StartDoctypeDeclHandler = forbidden
    parser.EntityDeclHandler = forbidden
    try:
        parser.Parse(raw, True)
    except expat.ExpatError as exc:
        raise FileFormatError(
            path,
            f"not well-formed XML: {expat.ErrorString(exc.code)}",
            line=exc.lineno,
            column=exc.offset + 1,
        ) from None
    except LookupError as exc:  # the XML declaration names an encoding Python lacks
        raise FileFormatError(
            path, f"the XML declaration names an unknown encoding ({exc}); valid: UTF-8, "
            "ISO-8859-1 and the other encodings Python knows", line=1,
        ) from None
    return builder.close(), lines, parents
