"""simshear.analysis.spec: the one place the analysis learns what a scene has (walls, circle, figures)."""

from __future__ import annotations

import dataclasses
import shutil

import h5py
import pytest

from simshear.analysis import boundary, report
from simshear.analysis.spec import FIGURES, analysis_spec, known_scenes
from simshear.errors import RunFileError


def test_simple_shear_has_four_walls_a_circle_and_every_figure():
    s = analysis_spec("simple_shear")
    assert s.shear and s.measurement_circle
    assert (s.walls.bottom, s.walls.left, s.walls.right, s.walls.top, s.walls.count) == (0, 1, 2, 3, 4)
    # the boundary module reads the same order
    assert (boundary.BOTTOM, boundary.LEFT, boundary.RIGHT, boundary.TOP) == (0, 1, 2, 3)
    assert s.figures_of(report.PARTS) == sum(FIGURES.values(), ())
    assert s.figures_of(("qp",)) == ("fig12_stress_fabric",)


def test_particles_has_no_shear_analysis():
    s = analysis_spec("particles")
    assert not s.shear and not s.measurement_circle and s.walls is None
    assert s.figures_of(report.PARTS) == ()


def test_the_spec_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        analysis_spec("simple_shear").shear = False


def test_an_unknown_scene_is_named():
    with pytest.raises(RunFileError, match="scene 'hopper'.*known scenes: " + ", ".join(known_scenes())):
        analysis_spec("hopper")


def test_a_run_file_of_an_unknown_scene_is_refused_naming_it(tiny_run, tmp_path):
    other = tmp_path / "other.h5"
    shutil.copy(tiny_run, other)
    with h5py.File(other, "r+") as f:
        f["parameters"].attrs["scene"] = "hopper"
    with pytest.raises(RunFileError, match="scene 'hopper'"):
        report.analyze_run(other)
