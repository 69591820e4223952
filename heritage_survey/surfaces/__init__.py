"""Structural surfaces: the shapes (:mod:`.shapes`) beside their fitting (:mod:`.fit`).

:class:`Plane`, :class:`Cylinder` and :class:`Cone` are frozen dataclasses in local
coordinates; :func:`fit_surface` fits each kind to a part's points and keeps the best by
the :class:`Parsimony` rule.
"""

from __future__ import annotations

from .fit import fit_surface
from .shapes import KINDS, MIN_POINTS, Cone, Cylinder, Parsimony, Plane, Surface, SurfaceFit

__all__ = ["Plane", "Cylinder", "Cone", "KINDS", "MIN_POINTS", "Parsimony", "Surface", "SurfaceFit", "fit_surface"]
