"""heritage_survey: drone surveys of irregular ancient buildings.

coarse cloud -> principal frame -> structural parts -> fitted surfaces -> per-surface
camera stations -> DJI missions -> flown images -> image pairs -> SfM and QA tables.

Examples
--------
>>> import heritage_survey as hs
>>> cam = hs.CAMERAS["p4rtk"]
>>> round(cam.distance_for_gsd(0.0032), 2)
11.67
"""

from __future__ import annotations

import logging

from .aircraft import AIRCRAFT, Aircraft
from .camera import CAMERAS, Camera
from .cloud import Anchor, GroundParams, PointCloud
from .errors import HeritageSurveyError
from .frame import LocalFrame, principal_frame
from .georef import Takeoff, georeference
from .io.clouds import read_point_cloud, write_point_cloud
from .io.exif import read_images
from .flown.join import JoinParams, join_flown
from .flown.pairs import PairParams, pairs_exhaustive, pairs_from_plan, pairs_sequential, pairs_spatial, pairs_summary
from .plan import plan_cone, plan_cylinder, plan_frustum, plan_plane
from .plan.route import RouteParams, route_plan
from .safety import Obstacles, SafetySettings, check_plan
from .segment import SegmentParams, Segmentation, segment_points, segment_structure
from .synthetic.simulate import GnssError, simulate_flight
from .surfaces import Cone, Cylinder, Parsimony, Plane, SurfaceFit, fit_surface
from .survey import Survey, SurveyParams, plan_survey

logging.getLogger(__name__).addHandler(logging.NullHandler())

__version__ = "0.1.0"

__all__ = [
    "AIRCRAFT",
    "Aircraft",
    "Anchor",
    "CAMERAS",
    "Camera",
    "Cone",
    "Cylinder",
    "GnssError",
    "GroundParams",
    "HeritageSurveyError",
    "JoinParams",
    "LocalFrame",
    "Obstacles",
    "PairParams",
    "Parsimony",
    "Plane",
    "PointCloud",
    "RouteParams",
    "SafetySettings",
    "SegmentParams",
    "Segmentation",
    "SurfaceFit",
    "Survey",
    "SurveyParams",
    "Takeoff",
    "check_plan",
    "fit_surface",
    "georeference",
    "join_flown",
    "pairs_exhaustive",
    "pairs_from_plan",
    "pairs_sequential",
    "pairs_spatial",
    "pairs_summary",
    "plan_cone",
    "plan_cylinder",
    "plan_frustum",
    "plan_plane",
    "plan_survey",
    "principal_frame",
    "read_images",
    "read_point_cloud",
    "route_plan",
    "segment_points",
    "segment_structure",
    "simulate_flight",
    "write_point_cloud",
    "__version__",
]
