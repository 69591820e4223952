"""Structural segmentation: the coarse cloud cut into structural parts.

Rooms: :mod:`.structure` (the parameters, the profiles and the recursive search, the
labels), :mod:`.cuts` (change points along one axis), :mod:`.ground` (terrain, clutter
and the points kept).
"""

from __future__ import annotations

from .structure import SegmentParams, Segmentation, segment_points, segment_structure

__all__ = ["SegmentParams", "Segmentation", "segment_points", "segment_structure"]
