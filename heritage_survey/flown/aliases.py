"""The alternatives a segment's alignment must beat to be trusted: the same path shifted
along its line by one to three stations (on a ring with alternating down-centre-up /
up-centre-down stations, two stations along shows the same pitch pattern), or moved
onto the line above or below (the next ring, the neighbouring sortie). Each alias is
scored with the alignment's own terms (:func:`heritage_survey.flown.hmm.path_log_likelihood`);
a segment whose alignment beats its best alias by less than a margin is in doubt.

Private to :mod:`heritage_survey.flown`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

#: the shifts tried: (stations along the line, lines up or down)
SHIFTS = ((1, 0), (-1, 0), (2, 0), (-2, 0), (3, 0), (-3, 0), (0, 1), (0, -1))


@dataclass(frozen=True)
class Lattice:
    """Every planned shot by (surface, line, station, shot kind), and which lines close."""

    index: dict            # (surface, line, station, kind) -> shot index
    surface: np.ndarray
    line: np.ndarray
    station: np.ndarray
    kind: np.ndarray
    n_stations: dict       # (surface, line) -> stations on the line
    closed: dict           # (surface, line) -> True for a ring

    @classmethod
    def of(cls, shots: pd.DataFrame, q: np.ndarray) -> "Lattice":
        surface = shots["surface_id"].astype(str).to_numpy()
        line = shots["line"].to_numpy(dtype=np.int64)
        station = shots["station"].to_numpy(dtype=np.int64)
        kind = shots["shot"].astype(str).to_numpy()
        index = {(s, int(ln), int(st), k): i for i, (s, ln, st, k) in enumerate(zip(surface, line, station, kind))}
        n_stations, closed = {}, {}
        for key, grp in pd.DataFrame({"s": surface, "l": line, "st": station, "i": np.arange(len(line))}).groupby(
                ["s", "l"], sort=False):
            g = grp.drop_duplicates("st").sort_values("st")
            n_stations[key] = int(g["st"].max()) + 1
            pos = q[g["i"].to_numpy()]
            if len(pos) >= 4:
                step = np.median(np.linalg.norm(np.diff(pos, axis=0), axis=1))
                closed[key] = bool(np.linalg.norm(pos[-1] - pos[0]) <= 1.5 * step)
            else:
                closed[key] = False
        return cls(index, surface, line, station, kind, n_stations, closed)

    def shifted(self, shots: np.ndarray, d_station: int, d_line: int) -> np.ndarray:
        """The alias of each assigned shot (-1 stays -1; -2 where the alias does not exist)."""
        out = np.full(shots.shape, -1, np.int64)
        for n, j in enumerate(shots):
            if j < 0:
                continue
            s, ln, st = self.surface[j], int(self.line[j]) + d_line, int(self.station[j]) + d_station
            key = (s, int(self.line[j]))
            if d_station and self.closed.get(key, False):
                st %= self.n_stations[key]
            out[n] = self.index.get((s, ln, st, self.kind[j]), -2)
        return out
