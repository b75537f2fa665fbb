"""Safe reading of SVG files: file checks, gzip (``.svgz``), defusedxml parsing, entity-bomb refusal.

Everything here raises :class:`~sketchmotion.errors.SVGError` with a one-line reason, before any
geometry is read (see :mod:`sketchmotion.svg.reader` for that).
"""

from __future__ import annotations

import os
import re
import zlib
from pathlib import Path
from xml.etree.ElementTree import Element, ParseError

from ..errors import SVGError

SVG_NAMESPACE = "http://www.w3.org/2000/svg"
MAX_FILE_BYTES = 50 * 1024 * 1024
"""Files (or decompressed ``.svgz``) larger than this are refused."""

_BINARY_SIGNATURES = {
    b"\x89PNG": "a PNG image",
    b"\xff\xd8\xff": "a JPEG image",
    b"GIF8": "a GIF image",
    b"%PDF": "a PDF document",
    b"PK\x03\x04": "a ZIP archive",
    b"RIFF": "a RIFF (WebP/AVI/WAV) file",
}


_ENTITY_RE = re.compile(r"<!ENTITY\s+(%\s*)?([^\s\"'>]+)\s+(\"[^\"]*\"|'[^']*'|[^>]*)>", re.IGNORECASE)


def read_svg_bytes(path: str | os.PathLike) -> bytes:
    """The bytes of an SVG file after the file-level checks (exists, regular, size, gzip).

    Raises :class:`SVGError` with a one-line reason.
    """
    file = Path(path)
    try:
        info = file.stat()
    except FileNotFoundError:
        raise SVGError(f"file not found: {file}") from None
    except OSError as exc:
        raise SVGError(f"cannot read {file}: {exc.strerror or exc}") from None
    if file.is_dir():
        raise SVGError(f"{file} is a folder, not an SVG file")
    if not file.is_file():
        raise SVGError(f"{file} is not a regular file")
    if info.st_size > MAX_FILE_BYTES:
        raise SVGError(f"{file.name} is too large ({info.st_size / 2**20:.0f} MB; the limit is {MAX_FILE_BYTES // 2**20} MB)")
    try:
        data = file.read_bytes()
    except OSError as exc:
        raise SVGError(f"cannot read {file}: {exc.strerror or exc}") from None
    if data[:2] == b"\x1f\x8b":
        data = _gunzip(data, file.name)
    return data


def parse_svg_root(data: bytes, name: str = "the SVG") -> Element:
    """Safely parse SVG bytes (defusedxml) and return the root ``<svg>`` element.

    Entity declarations are allowed only in the small, flat form editors write (Illustrator
    declares namespaces as entities); entities that reference other entities, parameter and
    external entities are refused as expansion bombs. Every error of the XML layer (malformed
    XML, an encoding declaration naming an unknown or unsupported codec, undecodable bytes, too
    deep nesting) is an :class:`SVGError`.
    """
    _check_text_like(data, name)
    import defusedxml.ElementTree as safe_tree
    from defusedxml import DefusedXmlException, DTDForbidden, EntitiesForbidden, ExternalReferenceForbidden

    def parse(allow_entities: bool) -> Element:
        return safe_tree.fromstring(data, forbid_dtd=False, forbid_entities=not allow_entities, forbid_external=True)

    try:
        try:
            root = parse(allow_entities=False)
        except EntitiesForbidden:
            _check_entities(data, name)
            root = parse(allow_entities=True)
    except ExternalReferenceForbidden:
        raise SVGError(f"{name} refers to external entities, which are not loaded (unsafe)") from None
    except (DTDForbidden, EntitiesForbidden) as exc:
        raise SVGError(f"{name}: refused unsafe entity declarations ({exc})") from None
    except ParseError as exc:
        message = str(exc)
        if "amplification" in message or "recursive entity" in message:
            raise SVGError(f"{name}: refused an entity-expansion bomb ({message})") from None
        raise SVGError(f"{name} is not well-formed XML ({message})") from None
    except RecursionError:
        raise SVGError(f"{name} nests elements too deeply to read") from None
    except (LookupError, ValueError) as exc:
        # An unknown codec name (LookupError), one the XML parser cannot stream (ValueError: utf-7,
        # utf-32, ...), undecodable bytes (UnicodeError, a ValueError).
        declared = _declared_encoding(data)
        what = f"its encoding {declared!r}" if declared else "it"
        raise SVGError(f"{name}: {what} cannot be read ({_first_line(exc)}); save it as UTF-8") from None
    except DefusedXmlException as exc:
        raise SVGError(f"{name}: refused unsafe XML ({_first_line(exc)})") from None
    namespace, local = split_tag(root.tag)
    if local != "svg" or namespace not in ("", SVG_NAMESPACE):
        shown = local if not namespace else f"{local} in namespace {namespace}"
        raise SVGError(f"{name} is XML but not SVG (the root element is <{shown}>, not <svg>)")
    return root


_ENCODING_RE = re.compile(rb"^\s*<\?xml[^>]*?encoding\s*=\s*[\"']([^\"']{0,40})[\"']")


def _declared_encoding(data: bytes) -> str | None:
    """The ``encoding`` of the XML declaration, if the file starts with one (for messages)."""
    match = _ENCODING_RE.match(data[:200].lstrip(b"\xef\xbb\xbf"))
    return match.group(1).decode("ascii", "replace") if match else None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:120] if text else exc.__class__.__name__


def _gunzip(data: bytes, name: str) -> bytes:
    inflater = zlib.decompressobj(16 + zlib.MAX_WBITS)
    try:
        out = inflater.decompress(data, MAX_FILE_BYTES + 1)
    except zlib.error as exc:
        raise SVGError(f"{name} is a damaged gzip file ({exc})") from None
    if len(out) > MAX_FILE_BYTES or inflater.unconsumed_tail:
        raise SVGError(f"{name} decompresses to more than {MAX_FILE_BYTES // 2**20} MB; refused")
    return out


def _check_text_like(data: bytes, name: str) -> None:
    if not data.strip():
        raise SVGError(f"{name} is empty")
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):  # UTF-16 with a byte-order mark: expat reads it
        return
    for signature, kind in _BINARY_SIGNATURES.items():
        if data.startswith(signature):
            raise SVGError(f"{name} is {kind}, not an SVG file")
    head = data[:8192]
    controls = sum(1 for byte in head if byte < 9 or 13 < byte < 32)
    if b"\x00" in head or controls > len(head) // 100:
        raise SVGError(f"{name} is a binary file, not an SVG file")
    text = data.lstrip()
    if text.startswith(b"\xef\xbb\xbf"):
        text = text[3:].lstrip()
    if not text.startswith(b"<"):
        raise SVGError(f"{name} is not XML (it does not start with '<')")


def _check_entities(data: bytes, name: str) -> None:
    """Refuse entity declarations other than a few flat ones (the classic bombs nest them)."""
    text = data.decode("utf-8", errors="replace")
    total = 0
    declarations = _ENTITY_RE.findall(text)
    for percent, entity, value in declarations:
        if percent:
            raise SVGError(f"{name}: refused parameter entities (possible entity-expansion bomb)")
        if value[:1] not in ("'", '"'):
            raise SVGError(f"{name} refers to external entities, which are not loaded (unsafe)")
        body = value[1:-1]
        if "&" in body or "%" in body:
            raise SVGError(f"{name}: refused an entity-expansion bomb (entity {entity!r} references other entities)")
        total += len(body)
    if len(declarations) > 100 or total > 4096:
        raise SVGError(f"{name}: refused {len(declarations)} entity declarations of {total} characters (possible entity-expansion bomb)")


def split_tag(tag: object) -> tuple[str, str]:
    """``"{namespace}local"`` -> ``(namespace, local)``; ``("#", "")`` for comments and processing instructions."""
    if not isinstance(tag, str):  # comments and processing instructions
        return "#", ""
    if tag.startswith("{"):
        namespace, local = tag[1:].split("}", 1)
        return namespace, local
    return "", tag
