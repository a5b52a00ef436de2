"""Specimen pictures and movies (simshear.render): what is drawn where, on which scale, and the
one-line errors of `simshear render`."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import ROOT, simshear
from matplotlib.image import imread

from simshear import render as rd
from simshear.cli import main
from simshear.errors import UsageError
from simshear.io.frames import frame_index, measurement_circle
from simshear.io.hdf5 import RunWriter, read_run
from simshear.scenes.facts import device_cell

HAS_IMAGEIO = importlib.util.find_spec("imageio") is not None
HAS_FFMPEG = HAS_IMAGEIO and importlib.util.find_spec("imageio_ffmpeg") is not None


@pytest.fixture(scope="module")
def no_frames_run(tmp_path_factory) -> Path:
    """A run file as a run killed before its first frame leaves it: parameters and status, no frame."""
    p = tmp_path_factory.mktemp("empty") / "empty.h5"
    RunWriter.create(p, (ROOT / "configs/tiny.yaml").read_text(), "simple_shear")
    return p


def test_frame_index_by_frame_by_strain_and_errors(tiny_run):
    run = read_run(tiny_run)
    g = run.frame_strains()
    n = run.n_frames
    assert frame_index(run) == n - 1
    assert frame_index(run, frame=-1) == n - 1 and frame_index(run, frame=1) == 1
    k = frame_index(run, strain=0.021)
    assert k == int(np.argmin(np.abs(g - 0.021)))
    assert abs(g[k] - 0.02) < 1e-3
    for kwargs in ({"frame": n}, {"frame": -n - 1}, {"strain": 0.5}, {"strain": 0.02, "frame": 0}):
        with pytest.raises(UsageError):
            frame_index(run, **kwargs)


def test_frame_view_lines_join_centres_and_wall_contacts_end_at_their_point(tiny_run):
    run = read_run(tiny_run)
    fr = run.frame(2)
    v = rd.frame_view(run, 2)
    c = fr.contacts
    pos = fr.particles["position"]
    pp = c["j"] >= 0
    assert pp.any() and (~pp).any()  # the tiny run has both kinds at gamma 0.02
    np.testing.assert_array_equal(v.segments[:, 0], pos[c["i"]])
    # the line runs from i along the normal over the branch length r_i + r_j - overlap (so that in a
    # periodic cell it ends at the image of j that i touches): centre j up to round-off
    scale = np.max(np.abs(pos))
    np.testing.assert_allclose(v.segments[pp, 1], pos[c["j"][pp]], rtol=0, atol=1e-13 * scale)
    np.testing.assert_array_equal(v.segments[~pp, 1], c["point"][~pp])
    # the measurement circle sits at the centre of the specimen's parallelogram, as the scene measures it
    centre, R = measurement_circle(run, fr.walls)
    corners = device_cell(fr.walls, run.config)
    np.testing.assert_allclose(centre, corners.mean(axis=0))
    assert R == run.config.measurement.circle_radius


def test_line_width_and_colour_follow_the_normal_force_on_the_runs_scale(tiny_run):
    run = read_run(tiny_run)
    with h5py.File(tiny_run) as f:
        fn_all = f["simshear/contacts/fn"][()]
    scale = rd.run_force_scale(run)
    assert scale == pytest.approx(fn_all.max())
    pic = rd.SpecimenPicture(rd.run_extent(run), scale, 0.004)
    for k in range(run.n_frames):
        v = rd.frame_view(run, k)
        pic.draw(v)
        fn = np.sort(np.clip(v.fn, 0, None))
        # drawn weakest first, so the strongest chains are on top
        np.testing.assert_allclose(pic.contacts.get_array(), fn)
        np.testing.assert_allclose(
            pic.contacts.get_linewidths(), np.maximum(rd.MIN_WIDTH_PT, pic.max_width_pt * fn / scale)
        )
        assert pic.norm.vmax == scale  # one colour scale for every frame
        assert len(pic.sliding.get_offsets()) == int(np.count_nonzero(v.sliding))
        # disks to scale: full axes of 2 r in data units
        np.testing.assert_allclose(pic.disks.get_widths(), 2 * v.radius)


def test_picture_shows_every_disk_where_it_is(tiny_run, tmp_path):
    run = read_run(tiny_run)
    out = tmp_path / "f.png"
    res = rd.render_frame(run, out, strain=0.04)
    k = res.frames[0]
    assert abs(res.strains[0] - 0.04) < 1e-3
    img = imread(out)[..., :3]
    assert img.shape[:2] == (640, 800)
    # data to pixel coordinates with the picture's own transform (origin of the image at the top)
    pic = rd.SpecimenPicture(rd.run_extent(run), rd.run_force_scale(run), 0.004)
    v = rd.frame_view(run, k)
    xy = pic.ax.transData.transform(v.centres)
    col = np.clip(np.round(xy[:, 0]).astype(int), 0, img.shape[1] - 1)
    row = np.clip(np.round(img.shape[0] - xy[:, 1]).astype(int), 0, img.shape[0] - 1)
    at_centres = img[row, col]
    white = np.all(at_centres > 0.99, axis=1)
    assert not white.any(), f"{white.sum()} disk centres drawn on white background"
    # a pixel in the margin left of the bottom-left corner of the specimen stays background
    corner = device_cell(v.walls, run.config)[0]
    px = pic.ax.transData.transform([corner[0] - 0.01, corner[1] + 0.01])
    assert np.all(img[int(img.shape[0] - px[1]), int(px[0])] > 0.99)


@pytest.mark.skipif(not HAS_IMAGEIO, reason="imageio not installed (pip install 'simshear[render]')")
def test_gif_movie_has_every_frame(tiny_run, tmp_path):
    import imageio.v3 as iio

    run = read_run(tiny_run)
    res = rd.render_movie(run, tmp_path / "m.gif", fps=5)
    frames = iio.imread(tmp_path / "m.gif", index=None)
    assert frames.shape[0] == run.n_frames == len(res.frames)
    assert frames.shape[1:3] == (640, 800)
    assert not np.array_equal(frames[0], frames[-1])  # the specimen moved between the first and last frame


@pytest.mark.skipif(not HAS_FFMPEG, reason="imageio-ffmpeg not installed (pip install 'simshear[render]')")
def test_mp4_movie_has_every_frame(tiny_run, tmp_path):
    import imageio.v2 as imageio

    run = read_run(tiny_run)
    rd.render_movie(run, tmp_path / "m.mp4", fps=4)
    with imageio.get_reader(tmp_path / "m.mp4") as r:
        assert r.count_frames() == run.n_frames
        assert r.get_data(0).shape[:2] == (640, 800)


def _cli(*args):
    return simshear(*args)  # in this process: the exit code and messages of the command line


@pytest.mark.parametrize(
    "args, code, words",
    [
        (["--frame", "99"], 2, "--frame 99"),
        (["--strain", "0.5"], 2, "no frame near it"),
        (["-o", "x.tiff"], 2, "unknown format 'tiff'"),
        (["--movie", "x.avi"], 2, "unknown format 'avi'"),
        (["--frame", "0", "--strain", "0"], 2, "give one of them"),
    ],
)
def test_render_bad_input_is_one_line(tiny_run, tmp_path, args, code, words):
    r = _cli("render", tiny_run, *args)
    assert r.returncode == code, r.stderr
    assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_render_run_without_frames_exits_4(no_frames_run, tmp_path):
    r = _cli("render", no_frames_run, "-o", tmp_path / "x.png")
    assert r.returncode == 4 and "no frames" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_render_cli_writes_the_picture(tiny_run, tmp_path):
    r = _cli("render", tiny_run, "--strain", "0.02", "-o", tmp_path / "p.png")
    assert r.returncode == 0, r.stderr
    assert "gamma = 0.02" in r.stdout and (tmp_path / "p.png").stat().st_size > 10_000


def test_movie_without_imageio_names_the_pip_install(tiny_run, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "imageio", None)  # import imageio now raises ImportError
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    assert main(["render", str(tiny_run), "--movie", str(tmp_path / "m.mp4")]) == 2
    err = capsys.readouterr().err
    assert "pip install 'simshear[render]'" in err and len(err.strip().splitlines()) == 1


def test_analyze_adds_one_specimen_picture_per_requested_strain(tiny_run, tmp_path):
    from simshear.analysis.report import analyze_runs

    res = analyze_runs([tiny_run], tmp_path / "a", strains=(0.0, 0.021, 0.04))
    run = read_run(tiny_run)
    g = run.frame_strains()
    want = {f"specimen_gamma{g[np.argmin(np.abs(g - s))]:.3f}.png" for s in (0.0, 0.021, 0.04)}
    assert want == {"specimen_gamma0.000.png", "specimen_gamma0.020.png", "specimen_gamma0.040.png"}
    got = {p.name for p in (tmp_path / "a").glob("specimen_*.png")}
    assert got == want
    assert {tmp_path / "a" / n for n in want} <= set(res.files)  # and reported as written


def test_a_non_ascii_file_name_under_the_c_locale(tiny_run, tmp_path):
    """Issue 24 case 7: with LC_ALL=C and neither UTF-8 mode nor locale coercion, Python holds a
    non-ASCII file name as lone surrogates, which matplotlib's font code refused (a TypeError, and
    `analyze` called the file damaged). The picture's title is the name's bytes read as UTF-8."""
    import os
    import shutil

    name = "lang_\u00fcn\u00ef.h5"
    shutil.copyfile(tiny_run, tmp_path / name)
    env = dict(os.environ, PYTHONUTF8="0", PYTHONCOERCECLOCALE="0", LC_ALL="C")
    env.pop("LANG", None)
    r = subprocess.run(
        [sys.executable, "-m", "simshear", "render", name, "-o", "p.png"],
        capture_output=True,
        cwd=tmp_path,
        env=env,
        timeout=180,
    )
    assert r.returncode == 0 and b"Traceback" not in r.stderr, r.stderr
    assert (tmp_path / "p.png").stat().st_size > 10_000
