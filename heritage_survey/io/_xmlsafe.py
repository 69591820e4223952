"""Safe handling of mission files: reading untrusted KMZ/KML, and the zip bytes writers write.

Files from others are hostile until proven otherwise. Readers here

* refuse ZIP entry names that climb out of the archive (``../``, absolute paths,
  drive letters, backslashes) and duplicate names (:class:`UntrustedFileError`);
* bound the uncompressed size of every entry and of the whole archive, from the
  headers *and* while streaming (a zip bomb may lie in its headers);
* refuse any ``<!DOCTYPE`` or ``<!ENTITY`` before parsing (billion laughs, external
  entities), then parse with lxml with entity resolution, DTD loading, the network
  and huge trees all off;
* report a file that is not a ZIP, lacks an entry, or holds broken XML as
  :class:`FileFormatError` naming the file and the entry.

Writers write through :mod:`heritage_survey.io._atomic` (all files or none).
"""

from __future__ import annotations

import logging
import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Iterable, Mapping

from lxml import etree

from ..errors import FileFormatError, FileReadError, UntrustedFileError

__all__ = [
    "ReadLimits",
    "DEFAULT_LIMITS",
    "check_entry_name",
    "read_zip_entries",
    "parse_xml",
    "read_xml_file",
    "zip_bytes",
]

log = logging.getLogger(__name__)

_CHUNK = 1 << 16
_DTD_RE = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


@dataclass(frozen=True)
class ReadLimits:
    """Bounds on what a reader accepts from an untrusted file (bytes; None = no limit)."""

    max_entry_bytes: int | None = 50_000_000
    max_total_bytes: int | None = 100_000_000
    max_entries: int | None = 10_000


DEFAULT_LIMITS = ReadLimits()


def check_entry_name(name: str, *, source: str) -> str:
    """Refuse a ZIP entry name that could escape the archive; return it normalised.

    Examples
    --------
    >>> check_entry_name("wpmz/template.kml", source="a.kmz")
    'wpmz/template.kml'
    >>> check_entry_name("../evil.kml", source="a.kmz")
    Traceback (most recent call last):
    ...
    heritage_survey.errors.UntrustedFileError: a.kmz: entry '../evil.kml' climbs out of the archive ...
    """
    bad = (
        not name
        or "\\" in name
        or "\x00" in name
        or name.startswith("/")
        or re.match(r"^[A-Za-z]:", name) is not None
        or ".." in PurePosixPath(name).parts
    )
    if bad:
        raise UntrustedFileError(
            source, f"entry {name!r} climbs out of the archive (absolute path, drive, backslash or '..'); refused"
        )
    return name


def read_zip_entries(
    path: str | os.PathLike,
    *,
    required: Iterable[str] = (),
    wanted: Iterable[str] | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> dict[str, bytes]:
    """Read entries of an untrusted ZIP (KMZ) within size limits.

    Parameters
    ----------
    path
        The archive.
    required
        Entry names that must be present (else :class:`FileFormatError`).
    wanted
        Entry names to return; None returns every entry (all still checked).
    limits
        Size bounds (:class:`ReadLimits`).

    Returns
    -------
    dict
        Entry name -> bytes, for the wanted entries present.

    Raises
    ------
    FileReadError
        The file cannot be opened.
    FileFormatError
        Not a ZIP, or a required entry is missing.
    UntrustedFileError
        Entry names that climb out, duplicates, or sizes over the limits.
    """
    src = str(path)
    required = list(required)
    try:
        zf = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise FileReadError(src, "no such file") from None
    except IsADirectoryError:
        raise FileReadError(src, "is a folder, not a KMZ file") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError) as exc:
        raise FileFormatError(src, f"not a KMZ/ZIP archive ({exc})") from None
    with zf:
        infos = zf.infolist()
        if limits.max_entries is not None and len(infos) > limits.max_entries:
            raise UntrustedFileError(src, f"{len(infos)} entries, more than the {limits.max_entries} accepted")
        seen: set[str] = set()
        total = 0
        for info in infos:
            check_entry_name(info.filename, source=src)
            if info.filename in seen:
                raise UntrustedFileError(src, f"entry {info.filename!r} appears twice; refused (ambiguous archive)")
            seen.add(info.filename)
            _check_size(src, info.filename, info.file_size, total + info.file_size, limits, "declares")
            total += info.file_size
        missing = [r for r in required if r not in seen]
        if missing:
            raise FileFormatError(
                src, f"missing entry {', '.join(map(repr, missing))}; the archive holds {sorted(seen) or 'nothing'}"
            )
        want = set(seen if wanted is None else wanted) & seen
        out: dict[str, bytes] = {}
        streamed = 0
        for info in infos:
            if info.filename not in want or info.is_dir():
                continue
            buf = bytearray()
            try:
                with zf.open(info) as fh:
                    while True:
                        chunk = fh.read(_CHUNK)
                        if not chunk:
                            break
                        buf += chunk
                        streamed += len(chunk)
                        _check_size(src, info.filename, len(buf), streamed, limits, "inflates to")
                        if len(buf) > info.file_size:
                            raise UntrustedFileError(
                                src, f"entry {info.filename!r} inflates beyond the {info.file_size} bytes its header "
                                "declares; refused (possible zip bomb)"
                            )
            except (zipfile.BadZipFile, EOFError, OSError, RuntimeError, NotImplementedError) as exc:
                if isinstance(exc, FileReadError):
                    raise
                raise FileFormatError(src, f"entry {info.filename!r} cannot be read ({exc})") from None
            out[info.filename] = bytes(buf)
        return out


def _check_size(src: str, name: str, entry: int, total: int, limits: ReadLimits, verb: str) -> None:
    if limits.max_entry_bytes is not None and entry > limits.max_entry_bytes:
        raise UntrustedFileError(
            src, f"entry {name!r} {verb} {entry} bytes, more than the {limits.max_entry_bytes} accepted (zip bomb?)"
        )
    if limits.max_total_bytes is not None and total > limits.max_total_bytes:
        raise UntrustedFileError(
            src, f"the archive {verb} more than the {limits.max_total_bytes} bytes accepted in all (zip bomb?)"
        )


def _decoded_head(data: bytes) -> bytes:
    """The bytes to scan for DTDs: UTF-16/32 text transcoded to UTF-8 first."""
    for bom, enc in ((b"\xff\xfe\x00\x00", "utf-32-le"), (b"\x00\x00\xfe\xff", "utf-32-be"),
                     (b"\xff\xfe", "utf-16-le"), (b"\xfe\xff", "utf-16-be")):
        if data.startswith(bom):
            return data.decode(enc, errors="replace").encode("utf-8")
    if len(data) > 1 and (data[0] == 0 or data[1] == 0):  # UTF-16 without BOM
        enc = "utf-16-be" if data[0] == 0 else "utf-16-le"
        return data.decode(enc, errors="replace").encode("utf-8")
    return data


def safe_parser(**options: bool) -> etree.XMLParser:
    """An lxml parser for untrusted XML: no entity resolution, no DTD, no network, no huge
    trees, processing instructions dropped; ``options`` add lxml parser flags."""
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False,
                           huge_tree=False, remove_pis=True, **options)


def parse_xml(data: bytes, *, source: str) -> etree._Element:
    """Parse untrusted XML bytes; return the root element.

    Raises
    ------
    UntrustedFileError
        When the text holds a ``<!DOCTYPE`` or ``<!ENTITY`` declaration.
    FileFormatError
        When the XML is broken (the message names ``source``, e.g. ``file.kmz:wpmz/template.kml``).

    Examples
    --------
    >>> parse_xml(b"<kml><a>1</a></kml>", source="x.kml").findtext("a")
    '1'
    >>> parse_xml(b'<!DOCTYPE k [<!ENTITY e "x">]><k>&e;</k>', source="x.kml")
    Traceback (most recent call last):
    ...
    heritage_survey.errors.UntrustedFileError: x.kml: declares a DOCTYPE or ENTITY ...
    """
    if _DTD_RE.search(_decoded_head(data)):
        raise UntrustedFileError(
            source, "declares a DOCTYPE or ENTITY (entity expansion / external entities); KML needs none, refused"
        )
    try:
        root = etree.fromstring(data, parser=safe_parser())
    except etree.XMLSyntaxError as exc:
        raise FileFormatError(source, f"broken XML ({exc})") from None
    if root is None:
        raise FileFormatError(source, "empty XML document")
    return root


def read_xml_file(path: str | os.PathLike, *, limits: ReadLimits = DEFAULT_LIMITS) -> etree._Element:
    """Read and safely parse a plain XML file (e.g. a .kml) within the entry size limit."""
    src = str(path)
    try:
        size = os.path.getsize(path)
        if limits.max_entry_bytes is not None and size > limits.max_entry_bytes:
            raise UntrustedFileError(src, f"{size} bytes, more than the {limits.max_entry_bytes} accepted")
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise FileReadError(src, "no such file") from None
    except IsADirectoryError:
        raise FileReadError(src, "is a folder, not a file") from None
    except PermissionError:
        raise FileReadError(src, "permission denied") from None
    return parse_xml(data, source=src)


def zip_bytes(entries: Mapping[str, bytes]) -> bytes:
    """A deterministic ZIP (fixed 1980-01-01 timestamps, deflated, entries in the order given)."""
    import io

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)
    return buf.getvalue()


