"""Writes plan_the_tower.ipynb from the cells below (run it after editing them), so the
notebook's source stays reviewable as plain Python. The tests execute the notebook."""

from pathlib import Path

import nbformat as nbf

CELLS = [
    ("md", """# Planning the survey of a tower, step by step

This notebook runs the whole chain of `heritage_survey` on the built-in twin of the Yellow Crane
Tower: coarse cloud → principal frame → structural parts → fitted surfaces → camera stations →
route and safety → DJI mission → simulated flight → join → image pairs."""),
    ("code", """import tempfile
from pathlib import Path

import pandas as pd
import heritage_survey as hs
from heritage_survey.synthetic import yellow_crane_tower
from heritage_survey.study import reproduce_case_study

pd.set_option("display.width", 160)
out = Path(tempfile.mkdtemp(prefix="heritage_survey_nb_"))"""),
    ("md", "## The coarse cloud\nA cloud of the twin in CGCS2000 / 3-degree Gauss-Kruger CM 114E, with ground, noise and outliers."),
    ("code", """twin = yellow_crane_tower()
cloud = twin.sample_cloud(80_000, seed=0)
cloud, twin.facts[["fact", "published", "model"]]"""),
    ("md", "## Frame, parts and fits\n`Survey.plan` cleans the cloud, finds the principal frame, segments and fits, then plans."),
    ("code", """params = hs.SurveyParams(camera="p4rtk", gsd_m=0.0032, baseline_m=2.0, side_overlap=0.64,
                         safety=hs.SafetySettings(clearance_m=5.0, min_height_m=30.0))
survey = hs.Survey.plan(cloud, params, name="yellow_crane_tower")
survey.parts[["name", "n_points", "z_min_m", "z_max_m"]]"""),
    ("code", """survey.fits[["part", "kind", "rms_m", "envelope_m", "chosen"]]"""),
    ("md", "## Stations, sorties and safety"),
    ("code", """survey.stations.groupby(["surface_id", "shot"]).size().unstack(fill_value=0)"""),
    ("code", """survey.sorties"""),
    ("code", """assert survey.is_safe, survey.violations
survey.violations"""),
    ("md", "## The case study, reproduced by computation"),
    ("code", """reproduce_case_study()[["surface", "figure", "published", "computed", "matches"]]"""),
    ("md", "## A DJI Pilot 2 mission (WPML KMZ), one file per sortie"),
    ("code", """from heritage_survey.io.wpml import read_wpml, write_wpml

takeoff_geo = survey.frame.to_wgs84([survey.settings["takeoff_xyz_m"]])
takeoff = hs.Takeoff(*takeoff_geo.iloc[0])
files = write_wpml(survey.stations, survey.frame, out / "wpml", aircraft="m3e", name="tower",
                   takeoff=takeoff, obstacles=survey.obstacles(), settings=survey.safety_settings())
read_wpml(files[0]).head()"""),
    ("md", "## After the flight: join the images back and build the pairs"),
    ("code", """from heritage_survey.flown.join import join_flown
from heritage_survey.flown.pairs import pairs_from_plan, pairs_summary
from heritage_survey.synthetic.simulate import simulate_flight

images = simulate_flight(survey.stations, survey.frame, gnss="rtk", seed=1)
joined = join_flown(survey.stations, images, survey.frame)
joined.summary[["surface_id", "planned", "flown", "matched", "missing"]]"""),
    ("code", """pairs = pairs_from_plan(joined.images, survey.stations)
pairs_summary(pairs, joined.images)[["kind", "pairs", "per_image_mean", "ratio_to_exhaustive"]]"""),
]


def build() -> nbf.NotebookNode:
    nb = nbf.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [nbf.v4.new_markdown_cell(src) if kind == "md" else nbf.v4.new_code_cell(src) for kind, src in CELLS]
    return nb


if __name__ == "__main__":
    path = Path(__file__).with_name("plan_the_tower.ipynb")
    nbf.write(build(), path)
    print(path)
