"""The images table as CSV: what ``heritage-survey ingest`` writes and ``pairs`` reads.

A CSV holds text only; :func:`read_images_csv` gives every column of the images schema
(:data:`heritage_survey.tables.IMAGES`) its dtype back: times as ``datetime64[ns]``,
numbers as ``float64`` or ``Int64``, text as ``object`` with ``""`` (never NaN) for an
empty field. Columns the schema does not know (the simulator's ``true_*`` truth, a
user's own notes) are kept as pandas reads them.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import pandas as pd

from ..errors import FileFormatError, FileReadError, TableError
from ..tables import IMAGES, validate
from ._atomic import write_bytes_atomically

__all__ = ["read_images_csv", "write_images_csv"]


def write_images_csv(images: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write an images table to ``path`` (CSV, UTF-8) atomically; return the path.

    Times are written as ISO 8601 text with their sub-seconds, so they read back equal.
    """
    validate(images, IMAGES, where="write_images_csv(images)")
    out = Path(path)
    if out.is_dir():
        raise FileReadError(out, "is a folder; give the CSV file to write (e.g. images.csv)")
    if not out.parent.is_dir():
        raise FileReadError(out, f"folder {out.parent} does not exist")
    text = images.to_csv(index=False, date_format="%Y-%m-%dT%H:%M:%S.%f")
    return write_bytes_atomically(out, text.encode("utf-8"))


def read_images_csv(path: str | os.PathLike) -> pd.DataFrame:
    """Read an images table written by :func:`write_images_csv` (or ``heritage-survey
    ingest``), with the schema's dtypes restored.

    Raises
    ------
    FileReadError
        The file is missing or unreadable.
    FileFormatError
        It is not CSV, or a column cannot hold its schema's values (the column and the
        first bad rows are named).
    TableError
        A required column of the images table is missing.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from heritage_survey.io.exif import read_images
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "a.jpg").write_bytes(b"")
    >>> f = write_images_csv(read_images(d, progress=False), d / "images.csv")
    >>> t = read_images_csv(f)
    >>> str(t["time"].dtype), str(t["width_px"].dtype), t["error"].tolist()
    ('datetime64[ns]', 'Int64', ['empty file'])
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise FileReadError(p, exc.strerror or str(exc)) from None
    try:
        df = pd.read_csv(io.BytesIO(raw), dtype={c: str for c in IMAGES.names})
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise FileFormatError(p, f"not a readable CSV ({str(exc).splitlines()[0]})") from None
    missing = [c for c in IMAGES.required if c not in df.columns]
    if missing:
        raise TableError(f"images table ({p}): missing columns {', '.join(map(repr, missing))}; "
                         f"an images table needs {', '.join(IMAGES.required)}")
    out: dict[str, pd.Series] = {}
    for name in df.columns:
        dtype = IMAGES.dtypes.get(name)
        s = df[name]
        try:
            if dtype is None:
                out[name] = s
            elif dtype == "object":
                out[name] = s.fillna("").astype(object)
            elif dtype == "datetime64[ns]":
                out[name] = pd.to_datetime(s, format="ISO8601").astype("datetime64[ns]")
            elif dtype == "Int64":
                out[name] = pd.to_numeric(s).astype("Int64")
            else:
                out[name] = pd.to_numeric(s).astype(dtype)
        except (ValueError, TypeError) as exc:
            raise FileFormatError(p, f"column {name!r} cannot be read as {dtype} ({exc})") from None
    return validate(pd.DataFrame(out, index=df.index), IMAGES, where=str(p))
