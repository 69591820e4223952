"""A tiny stations table for examples: one ring of straight shots round a tower."""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["ring_stations"]


def ring_stations(n: int = 8, radius_m: float = 27.0, z_m: float = 30.0, surface_id: str = "A") -> pd.DataFrame:
    """One ring of ``n`` straight (``center``) shots at ``radius_m`` about the local z axis,
    ``z_m`` up, each looking at the axis: a valid stations table
    (:data:`heritage_survey.tables.STATIONS`) for examples and small tests.

    Examples
    --------
    >>> ring = ring_stations()
    >>> ring["shot_id"].tolist()[:2], float(ring["x_m"].iloc[0])
    (['A-L0-S000-center', 'A-L0-S001-center'], 27.0)
    """
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return pd.DataFrame({
        "shot_id": [f"{surface_id}-L0-S{j:03d}-center" for j in range(n)],
        "waypoint_id": [f"{surface_id}-L0-S{j:03d}" for j in range(n)],
        "surface_id": surface_id, "surface_kind": "cylinder", "line": 0, "station": np.arange(n), "shot": "center",
        "x_m": radius_m * np.cos(th), "y_m": radius_m * np.sin(th), "z_m": float(z_m),
        "dir_x": -np.cos(th), "dir_y": -np.sin(th), "dir_z": 0.0, "pitch_deg": 0.0,
        "target_x_m": np.nan, "target_y_m": np.nan, "target_z_m": np.nan, "distance_m": np.nan, "gsd_m": np.nan,
    })
