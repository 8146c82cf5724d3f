"""Issue 10, item 11: the quality report says when a mesh is below what MPAS users accept, and
what to change."""

from __future__ import annotations

import copy

import pytest

from sphcvt.cli._common import report_quality
from sphcvt.grids.quality import MPAS_LIMITS, mpas_verdict, quality_report

from _grids_helpers import random_mesh, small_grid, small_mesh

# the numbers of the issue's ``sphcvt grid --refine 30,60,2000,240,480`` (default tol 1e-4)
REFINED = {
    "nCells": 2943, "obtuse_triangles": 1, "max_triangle_angle_deg": 91.1,
    "cellQuality": {"min": 0.09}, "dvEdge_over_dcEdge": {"min": 0.06}, "short_edges": 61,
    "triangleAngleQuality": {"min": 0.45}, "polygons": {"5": 192, "6": 2571, "7": 180},
    "r_rms": 9.4e-5, "width_gradient_max": 0.195, "low_quality_cells": 387,
    "low_quality_cells_at_defects": 384,
}


def test_refined_grid_of_the_issue_is_flagged_with_advice():
    v = mpas_verdict(REFINED, variable=True)
    assert v["acceptable"] is False
    text = " ".join(v["problems"])
    for word in ("obtuse", "cellQuality min 0.09", "dvEdge / dcEdge", "triangleAngleQuality"):
        assert word in text
    assert not v["checks"]["obtuse_triangles"]["ok"] and v["checks"]["defects_share"]["ok"]
    assert "--tol" in v["advice"][0] and "--max-evals" in v["advice"][0]  # not converged
    assert any("pentagon/heptagon" in a for a in v["advice"])
    assert "360" in v["notes"][0]  # 192 + 180 - 12 defects, expected in a transition zone


def test_advice_follows_the_cause():
    converged = dict(REFINED, r_rms=5e-7, low_quality_cells_at_defects=10)
    v = mpas_verdict(converged, variable=True)
    assert not any("--tol" in a for a in v["advice"]) and v["advice"]  # something else to try
    steep = dict(converged, width_gradient_max=0.6)
    assert any("--transition-km" in a for a in mpas_verdict(steep, variable=True)["advice"])
    # defects on a uniform-width grid are a problem, not a note
    uniform = mpas_verdict(dict(copy.deepcopy(REFINED), obtuse_triangles=0,
                                cellQuality={"min": 0.6}, dvEdge_over_dcEdge={"min": 0.4},
                                triangleAngleQuality={"min": 0.75}), variable=False)
    assert not uniform["acceptable"] and "not hexagons" in uniform["problems"][0]
    ok = mpas_verdict(dict(REFINED, obtuse_triangles=0, cellQuality={"min": 0.6},
                           dvEdge_over_dcEdge={"min": 0.4}, triangleAngleQuality={"min": 0.75},
                           polygons={"5": 12, "6": 2931}), variable=False)
    assert ok["acceptable"] and not ok["problems"] and not ok["advice"]
    assert mpas_verdict(REFINED, limits={"cellQuality_min": 0.05}, variable=True)[
        "checks"]["cellQuality_min"]["ok"]


def test_quality_report_carries_the_verdict():
    good = quality_report(small_mesh(3), width=small_grid(3).width)
    assert good["verdict"]["acceptable"], good["verdict"]["problems"]
    assert good["dvEdge_over_dcEdge"]["min"] >= MPAS_LIMITS["dvEdge_over_dcEdge_min"]
    assert good["defects"] == 12 and good["width_gradient_max"] == pytest.approx(0.0)
    bad = quality_report(random_mesh(), residuals=False)
    assert not bad["verdict"]["acceptable"]
    assert bad["obtuse_triangles"] > 0 and "obtuse" in bad["verdict"]["problems"][0]


def test_cli_prints_problems_and_advice(capsys):
    report_quality("grid", mpas_verdict(REFINED, variable=True))
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("sphcvt grid: warning: mesh below what MPAS users accept: 1 obtuse")
    assert any(line.startswith("sphcvt grid: advice: optimise further") for line in err)
    report_quality("grid", {"acceptable": True, "problems": [], "advice": []})
    assert capsys.readouterr().err == ""
