"""After the flight: flown images joined to the plan, and the image pairs to match.

Rooms: :mod:`.join` (images <-> planned shots, by position or by sequence),
:mod:`.sequence` (the sequence-and-time alignment the join falls back on),
:mod:`.pairs` (pairs from the flight path) and :mod:`._pairs_base` (COLMAP's baseline
generators and the machinery the pairs share).
"""

from __future__ import annotations

from .join import MATCH_STATUSES, JoinParams, JoinResult, join_flown, plan_tolerances
from .pairs import KINDS, PairParams, pairs_exhaustive, pairs_from_plan, pairs_sequential, pairs_spatial, pairs_summary

__all__ = [
    "KINDS",
    "MATCH_STATUSES",
    "JoinParams",
    "JoinResult",
    "PairParams",
    "join_flown",
    "pairs_exhaustive",
    "pairs_from_plan",
    "pairs_sequential",
    "pairs_spatial",
    "pairs_summary",
    "plan_tolerances",
]
