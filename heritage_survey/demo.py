"""The main job on the built-in twin of the Yellow Crane Tower (``make demo``).

Builds the twin, samples its coarse cloud, plans the survey end to end with the case
study's settings, reproduces the study's figures by computation, exports the missions
in every format, and writes every table to an output folder.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .cloud import PointCloud
from .georef import Takeoff
from .io.clouds import write_point_cloud
from .io.tables import write_csv_tables
from .safety import SafetySettings
from .study import STUDY_INPUTS, StudyInputs, reproduce_case_study
from .plan import taper_comparison
from .surfaces import Cone
from .plan.parts import is_roof
from .survey import Survey, SurveyParams
from .synthetic import yellow_crane_tower

__all__ = ["DemoResult", "run_demo", "study_survey_params"]

log = logging.getLogger(__name__)


@dataclass
class DemoResult:
    out_dir: Path
    survey: Survey
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


def study_survey_params(inputs: StudyInputs = STUDY_INPUTS, **overrides) -> SurveyParams:
    """The case study's planning settings as :class:`SurveyParams` (standoffs, chords,
    overlap, tilt shift and the minimum safe height), for a twin or a real cloud."""
    kw = dict(
        camera=inputs.camera,
        distance_m=inputs.cylinder_distance_m,
        gsd_m=None,
        baseline_m=inputs.cylinder_baseline_m,
        side_overlap=inputs.cylinder_side_overlap,
        roof_gsd_m=inputs.cone_gsd_m,
        roof_baseline_m=inputs.cone_baseline_m,
        tilt_shift_m=inputs.cone_tilt_shift_m,
        follow_taper=False,
        safety=SafetySettings(clearance_m=5.0, min_height_m=inputs.cylinder_z_min_m),
    )
    kw.update(overrides)
    return SurveyParams(**kw)


def _gsd_mm(t: pd.DataFrame) -> pd.DataFrame:
    """GSD columns in millimetres for printing (``gsd_min_m`` -> ``gsd_min_mm``)."""
    cols = {c: c[:-2] + "_mm" for c in t.columns if c.startswith("gsd") and c.endswith("_m")}
    return t.assign(**{c: t[c] * 1e3 for c in cols}).rename(columns=cols)


def _per_part(survey: Survey) -> pd.DataFrame:
    st = survey.stations
    photo = st[st["shot"] != "transit"]
    g = photo.groupby("surface_id")
    t = pd.DataFrame({
        "kind": g["surface_kind"].first(),
        "lines": g["line"].nunique(),
        "stations": g["waypoint_id"].nunique(),
        "images": g.size(),
        "gsd_min_mm": g["gsd_m"].min() * 1e3,
        "gsd_max_mm": g["gsd_m"].max() * 1e3,
        "distance_m": g["distance_m"].median(),
    }).reset_index().rename(columns={"surface_id": "part"})
    return t


def run_demo(out_dir: str | Path = "demo_output", *, n_points: int = 200_000, seed: int = 0) -> DemoResult:
    """Run the demo and write its files to ``out_dir``; returns the tables it printed."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    twin = yellow_crane_tower()
    cloud = twin.sample_cloud(n_points, seed=seed)
    survey = Survey.plan(cloud, study_survey_params(), name="yellow_crane_tower")
    res = DemoResult(out, survey)
    plan = survey.result
    res.tables["twin: published facts and the model's own measures"] = twin.facts
    res.tables["parts (segmentation of the twin's cloud)"] = plan.parts[
        ["name", "n_points", "z_min_m", "z_max_m", "cut_axis", "cut_position_m", "radius_q95_m"]]
    fit_cols = [c for c in ("part", "kind", "rms_m", "rms_ratio", "envelope_axis_radius_m", "envelope_m", "radius_m",
                            "base_radius_m", "height_m", "top_m", "half_angle_deg", "chosen", "reason")
                if c in plan.fits_table]
    res.tables["surface fits (every candidate)"] = plan.fits_table[fit_cols]
    res.tables["case study reproduced by computation"] = reproduce_case_study()
    res.tables["stations per part"] = _per_part(survey)
    body = plan.fits["A"].best
    if isinstance(body, Cone) and not is_roof(body):
        sp = plan.params
        res.tables["tapering body: GSD spread of single-radius rings vs rings that follow the taper"] = _gsd_mm(
            taper_comparison(body, sp.camera, distance_m=sp.distance_m, gsd_m=sp.gsd_m, baseline_m=sp.baseline_m,
                             side_overlap=sp.side_overlap, z_min_m=float(survey.stations.loc[
                                 survey.stations.surface_id == "A", "z_m"].min()),
                             z_max_m=float(plan.parts.iloc[0]["z_max_m"])))
    res.tables["sorties"] = survey.sorties
    res.tables["safety violations"] = survey.violations

    # files
    plan_dir = survey.save(out / "plan")
    res.files += sorted(p for p in plan_dir.iterdir() if p.is_file())
    res.files.append(write_point_cloud(out / "twin_cloud.ply", cloud))
    res.files.append(write_point_cloud(out / "twin_parts.ply", _labelled_building(survey),
                                       labels=plan.segmentation.labels))
    res.files += write_csv_tables({out / fname: res.tables[key] for fname, key in (
        ("case_study.csv", "case study reproduced by computation"),
        ("twin_facts.csv", "twin: published facts and the model's own measures"),
        ("stations_per_part.csv", "stations per part"))})
    res.files += _export_all(survey, out / "missions")
    res.files += _fly_join_pair(survey, out / "flight", res, seed=seed)
    return res


def _fly_join_pair(survey: Survey, out: Path, res: DemoResult, *, seed: int) -> list[Path]:
    """Simulate the RTK flight of the plan, join the images back, build the pairs."""
    from .io.colmap import write_pairs
    from .flown.join import join_flown
    from .flown.pairs import pairs_from_plan, pairs_sequential, pairs_spatial, pairs_summary
    from .synthetic.simulate import simulate_flight

    out.mkdir(parents=True, exist_ok=True)
    images = simulate_flight(survey.stations, survey.frame, gnss="rtk", seed=seed)
    images = images.drop(columns=[c for c in images.columns if c.startswith("true_")])
    joined = join_flown(survey.stations, images, survey.frame)
    pairs = pairs_from_plan(joined.images, survey.stations)
    survey.images, survey.pairs = joined.images, pairs
    n = len(images)
    baselines = pd.DataFrame([
        {"method": "from the plan (this package)", "pairs": len(pairs)},
        {"method": "COLMAP spatial (50 nearest, 100 m)", "pairs": len(pairs_spatial(joined.images))},
        {"method": "COLMAP sequential (10, quadratic)", "pairs": len(pairs_sequential(joined.images))},
        {"method": "exhaustive (counted, not built)", "pairs": n * (n - 1) // 2},
    ])
    baselines["ratio_to_exhaustive"] = baselines["pairs"] / (n * (n - 1) // 2)
    res.tables["join of the simulated RTK flight"] = joined.summary
    res.tables["pairs from the flight path"] = pairs_summary(pairs, joined.images)
    res.tables["pairs against the baselines"] = baselines
    files = write_csv_tables({out / name: table for name, table in (
        ("images_joined.csv", joined.images), ("join_summary.csv", joined.summary),
        ("missing_shots.csv", joined.missing), ("pairs.csv", pairs), ("pairs_baselines.csv", baselines))})
    files.append(write_pairs(pairs, out / "pairs.txt"))
    return files


def _labelled_building(survey: Survey) -> PointCloud:
    """The cleaned cloud that was segmented, back in the cloud's CRS (one label a point)."""
    fr = survey.frame
    return PointCloud(fr.from_local(survey.result.segmented_points), crs=fr.crs, anchor=fr.anchor)


def _export_all(survey: Survey, out: Path) -> list[Path]:
    takeoff_local = np.asarray(survey.settings["takeoff_xyz_m"], dtype=float).reshape(1, 3)
    geo = survey.frame.to_wgs84(takeoff_local)
    takeoff = Takeoff(float(geo.lon[0]), float(geo.lat[0]), float(geo.h_ellps_m[0]))
    files: list[Path] = []
    files += survey.export("wpml", out / "wpml", aircraft="m3e", takeoff=takeoff)
    files += survey.export("kml", out / "kml", aircraft="p4rtk", takeoff=takeoff)
    files += survey.export("litchi", out / "litchi", takeoff=takeoff)
    files += survey.export("geojson", out / "geojson")
    return files
