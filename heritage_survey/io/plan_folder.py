"""The plan folder: what ``heritage-survey plan`` writes and ``export`` / ``pairs`` read
(:meth:`heritage_survey.survey.Survey.save` and :meth:`~heritage_survey.survey.Survey.load`).

Files:

``stations.parquet``
    The routed stations table (the plan itself; what ``export`` reads).
``stations.csv``
    The same table as text, for looking at in a spreadsheet.
``parts.csv``, ``fits.csv``, ``surfaces.csv``, ``sorties.csv``, ``violations.csv``
    The tables of the stages before, where the plan has them.
``frame.json``
    The local frame (:meth:`heritage_survey.frame.LocalFrame.to_json`).
``obstacles.npy``
    The coarse cloud's points in the local frame (float32), for the safety checks.
``plan.json``
    The settings: name, camera, safety settings, take-off point.

The whole folder is written in one atomic step (all files or none).
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..errors import FileReadError, ParameterError
from ..frame import LocalFrame
from ..tables import STATIONS, validate
from ._atomic import write_files_atomically

__all__ = ["PLAN_FILES", "PlanFolder", "TABLE_FILES", "read_plan_folder", "write_plan_folder"]

#: the files a plan folder must hold
PLAN_FILES = ("stations.parquet", "frame.json", "plan.json")
#: the tables written as CSV where the plan has them
TABLE_FILES = ("parts", "fits", "surfaces", "sorties", "violations")


@dataclass(frozen=True)
class PlanFolder:
    """What a plan folder holds."""

    stations: pd.DataFrame
    frame: LocalFrame
    settings: dict[str, Any]
    obstacle_points: np.ndarray | None
    tables: Mapping[str, pd.DataFrame]


def _csv(table: pd.DataFrame) -> bytes:
    return table.to_csv(index=False).encode("utf-8")


def _parquet(table: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    table.to_parquet(buf, index=False)
    return buf.getvalue()


def _npy(points: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, points, allow_pickle=False)
    return buf.getvalue()


def write_plan_folder(plan_dir: str | os.PathLike, *, stations: pd.DataFrame, frame: LocalFrame,
                      settings: Mapping[str, Any], obstacle_points: np.ndarray | None = None,
                      tables: Mapping[str, pd.DataFrame | None] | None = None) -> Path:
    """Write a plan folder (all files or none); return its path.

    ``obstacle_points`` are stored as float32 (centimetres are plenty for clearance
    checks); ``tables`` are any of :data:`TABLE_FILES`.
    """
    validate(stations, STATIONS, where="write_plan_folder(stations)")
    d = Path(plan_dir)
    files: dict[Path, bytes] = {
        d / "stations.parquet": _parquet(stations),
        d / "stations.csv": _csv(stations),
    }
    for name, table in (tables or {}).items():
        if name not in TABLE_FILES:
            raise ParameterError("tables", name, "tables named " + ", ".join(TABLE_FILES), where="write_plan_folder")
        if table is not None:
            files[d / f"{name}.csv"] = _csv(table)
    files[d / "frame.json"] = frame.to_json().encode("utf-8")
    if obstacle_points is not None:
        files[d / "obstacles.npy"] = _npy(np.asarray(obstacle_points, dtype=np.float32))
    files[d / "plan.json"] = json.dumps(dict(settings), indent=2, default=float).encode("utf-8")
    write_files_atomically(files)
    return d


def read_plan_folder(plan_dir: str | os.PathLike) -> PlanFolder:
    """Read a plan folder written by :func:`write_plan_folder`.

    Raises
    ------
    FileReadError
        A required file is missing, or ``plan.json`` / ``frame.json`` is not valid.
    TableError
        ``stations.parquet`` is not a valid stations table.
    """
    d = Path(plan_dir)
    for f in PLAN_FILES:
        if not (d / f).is_file():
            raise FileReadError(d / f, f"missing: a plan folder holds {', '.join(PLAN_FILES)} (and obstacles.npy)")
    try:
        settings = json.loads((d / "plan.json").read_text())
        frame = LocalFrame.from_json((d / "frame.json").read_text())
    except (ValueError, KeyError) as exc:
        raise FileReadError(d, f"plan.json or frame.json is not valid ({exc})") from None
    stations = validate(pd.read_parquet(d / "stations.parquet"), STATIONS, where=str(d / "stations.parquet"))
    obstacles = None
    if (d / "obstacles.npy").is_file():
        obstacles = np.load(d / "obstacles.npy", allow_pickle=False).astype(np.float64)
    tables = {nm: pd.read_csv(d / f"{nm}.csv") for nm in ("sorties", "violations") if (d / f"{nm}.csv").is_file()}
    return PlanFolder(stations, frame, settings, obstacles, tables)
