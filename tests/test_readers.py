"""The exports opened by the programs people use: OVITO's Python module reads the GSD and VTP files,
ParaView's pvpython opens the .pvd and the .xmf and renders them. Each test skips, with the reason,
where its reader is not installed (`make install-extras install-paraview` installs both; CI does)."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from matplotlib.image import imread

from simshear.io.export import export_run, gsd_box
from simshear.io.hdf5 import read_run

HAS_OVITO = importlib.util.find_spec("ovito") is not None
HAS_GSD = importlib.util.find_spec("gsd") is not None
HAS_VTK = importlib.util.find_spec("vtk") is not None
PVPYTHON = shutil.which("pvpython")
XVFB = shutil.which("Xvfb")
# Debian's pvpython renders through GLX only: without an X display it crashes even with
# --force-offscreen-rendering, so it gets a virtual one (Xvfb) unless a display exists.
PV_REASON = (
    "ParaView's pvpython not installed (make install-paraview: Debian paraview python3-paraview)"
    if PVPYTHON is None
    else "no X display and no Xvfb for pvpython (Debian xvfb)"
    if not (os.environ.get("DISPLAY") or XVFB)
    else ""
)
FLOAT32 = 1e-7  # m: positions of at most 0.3 m in single precision


@pytest.mark.skipif(not HAS_OVITO, reason="ovito not installed (pip install 'simshear[readers]')")
@pytest.mark.skipif(not HAS_GSD, reason="gsd not installed (pip install 'simshear[export]')")
def test_ovito_reads_the_gsd_export(tiny_run, tmp_path):
    from ovito.io import import_file

    run = read_run(tiny_run)
    res = export_run(run, "gsd", tmp_path)
    pipeline = import_file(str(res.paths[0]))
    assert pipeline.source.num_frames == run.n_frames
    k = 2
    fr = run.frame(k)
    data = pipeline.compute(k)
    box, centre = gsd_box(run, fr)
    n = len(fr.particles["radius"])
    assert data.particles.count == n
    np.testing.assert_allclose(data.particles["Radius"], fr.particles["radius"], rtol=1e-6)
    pos = np.asarray(data.particles.positions)
    np.testing.assert_allclose(pos[:, :2] + centre, fr.particles["position"], atol=FLOAT32)
    np.testing.assert_allclose(
        data.particles["Velocity"][:, :2], fr.particles["velocity"], rtol=1e-6, atol=1e-9
    )
    # OVITO's cell is the sheared specimen: a1 = (Lx, 0), a2 = (xy Ly, Ly)
    cell = np.asarray(data.cell[...])
    assert data.cell.is2D
    np.testing.assert_allclose(cell[:2, 0], [box[0], 0.0], atol=1e-9)
    np.testing.assert_allclose(cell[:2, 1], [box[3] * box[1], box[1]], atol=1e-9)
    pp = fr.contacts["j"] >= 0
    assert data.particles.bonds.count == int(pp.sum())
    np.testing.assert_allclose(data.particles.bonds["fn"], fr.contacts["fn"][pp], rtol=1e-6)
    assert data.attributes["simshear/shear_strain"] == pytest.approx(fr.shear_strain)


@pytest.mark.skipif(not HAS_OVITO, reason="ovito not installed (pip install 'simshear[readers]')")
@pytest.mark.skipif(not HAS_VTK, reason="vtk not installed (pip install 'simshear[export]')")
def test_ovito_reads_the_vtp_particles(tiny_run, tmp_path):
    from ovito.io import import_file

    run = read_run(tiny_run)
    export_run(run, "vtp", tmp_path)
    pipeline = import_file(str(tmp_path / "particles_*.vtp"))  # the sequence of frames, as in the README
    assert pipeline.source.num_frames == run.n_frames
    k = run.n_frames - 1
    fr = run.frame(k)
    data = pipeline.compute(k)
    assert data.particles.count == len(fr.particles["radius"])
    np.testing.assert_allclose(data.particles["Radius"], fr.particles["radius"], rtol=1e-6)
    np.testing.assert_allclose(
        np.asarray(data.particles.positions)[:, :2], fr.particles["position"], atol=FLOAT32
    )
    # "v" and "omega" are the names OVITO maps to its Velocity and Angular Velocity properties
    np.testing.assert_allclose(
        data.particles["Velocity"][:, :2], fr.particles["velocity"], rtol=1e-6, atol=1e-9
    )
    np.testing.assert_allclose(
        data.particles["Angular Velocity"][:, 2], fr.particles["angular_velocity"], rtol=1e-6, atol=1e-6
    )


class _Xvfb:
    """A private X display: Xvfb picks a free display number itself and prints it when it is ready
    (-displayfd); `xvfb-run -a` guesses a number and, with two test workers starting at once, both
    guessed the same one and pvpython aborted."""

    def __enter__(self) -> str:
        self.proc = subprocess.Popen(
            [XVFB, "-displayfd", "1", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        number = self.proc.stdout.readline().strip()
        assert number.isdigit(), f"Xvfb did not start (exit {self.proc.poll()})"
        return f":{number}"

    def __exit__(self, *exc) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=30)


@pytest.fixture(scope="module")
def display():
    """An X display for pvpython: $DISPLAY, or an Xvfb of our own."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    with _Xvfb() as d:
        yield d


def _pv_failed_to_start(r: subprocess.CompletedProcess) -> bool:
    # killed by a signal (SIGABRT / SIGSEGV) or no X connection: pvpython never got to read the file
    return r.returncode < 0 or r.returncode in (134, 139) or "bad X server connection" in r.stdout + r.stderr


def _pv_run(args: list[str], display: str, attempts: int = 4) -> subprocess.CompletedProcess:
    """pvpython ARGS on ``display``. Debian's pvpython 5.11 sometimes aborts while creating its GLX
    window on Xvfb (SIGABRT in vtkXOpenGLRenderWindow::CreateAWindow, before reading anything; 3 of 16
    runs of this module on a loaded 2-core machine), and once, in a full CI rehearsal under load, found
    no X server on a display its worker's Xvfb had announced. A run that failed to start is tried again
    on a fresh Xvfb of its own, up to ``attempts`` times; a run that exits by itself is returned as it
    is, so a failure to read or render the file still fails the test."""
    # importing ovito in this process sets QT_PLUGIN_PATH and QT_QPA_PLATFORM for its own Qt: not for
    # ParaView's
    env = {k: v for k, v in os.environ.items() if not k.startswith("QT_")}

    def once(d: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [PVPYTHON, "--force-offscreen-rendering", *args],
            capture_output=True,
            text=True,
            timeout=300,
            env=env | {"DISPLAY": d},
        )

    r = once(display)
    for _ in range(attempts - 1):
        if not _pv_failed_to_start(r) or XVFB is None:
            break
        with _Xvfb() as fresh:
            r = once(fresh)
    return r


def _pvpython(path: Path, kind: str, shot: Path, display: str) -> dict:
    r = _pv_run([str(ROOT / "tests/readers/pv_probe.py"), str(path), kind, str(shot)], display)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("PROBE ")]
    assert lines, f"pvpython failed (exit {r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[:1500]}"
    return json.loads(lines[-1][len("PROBE ") :])


def _not_blank(shot: Path, shape=(300, 400)) -> None:
    img = imread(shot)[..., :3]
    assert img.shape[:2] == shape
    background = np.all(np.isclose(img, img[0, 0]), axis=2)
    assert 0.01 < 1 - background.mean() < 0.9, "the screenshot shows nothing but the background"


@pytest.mark.skipif(bool(PV_REASON), reason=PV_REASON or "-")
@pytest.mark.skipif(not HAS_VTK, reason="vtk not installed (pip install 'simshear[export]')")
def test_paraview_opens_the_pvd(tiny_run, tmp_path, display):
    run = read_run(tiny_run)
    res = export_run(run, "vtp", tmp_path / "v")
    got = _pvpython(res.paths[0], "pvd", tmp_path / "pvd.png", display)
    times = [run.frame(k).time for k in range(run.n_frames)]
    np.testing.assert_allclose(got["times"], times)
    fr = run.frame(0)
    particles, contacts, walls = (got["blocks"][str(i)] for i in range(3))  # parts 0, 1, 2 of the .pvd
    assert particles["points"] == particles["cells"] == len(fr.particles["radius"])
    assert {"radius", "v", "omega"} <= set(particles["point_arrays"])
    assert contacts["cells"] == len(fr.contacts["i"]) and {"fn", "ft", "force"} <= set(
        contacts["cell_arrays"]
    )
    assert walls["cells"] == len(fr.walls)
    _not_blank(tmp_path / "pvd.png")
    # the README's script: disks to scale and contacts coloured by fn, written offscreen
    shot = tmp_path / "specimen.png"
    script = str(ROOT / "scripts/paraview_specimen.py")
    r = _pv_run([script, str(res.paths[0]), "--frame", "2", "--screenshot", str(shot)], display)
    assert "wrote" in r.stdout, r.stderr[-2000:]
    _not_blank(shot, (640, 800))


@pytest.mark.skipif(bool(PV_REASON), reason=PV_REASON or "-")
def test_paraview_opens_the_xdmf_in_place(tiny_run, tmp_path, display):
    run = read_run(tiny_run)
    res = export_run(run, "xdmf", tmp_path / "x")
    got = _pvpython(res.paths[0], "xdmf", tmp_path / "xdmf.png", display)
    np.testing.assert_allclose(got["times"], [run.frame(k).time for k in range(run.n_frames)])
    fr = run.frame(0)
    b = got["blocks"]
    assert b["particles"]["points"] == len(fr.particles["radius"])
    assert {"radius", "velocity", "angular_velocity"} <= set(b["particles"]["point_arrays"])
    assert b["contacts"]["points"] == len(fr.contacts["i"])
    assert b["walls"]["cells"] == len(fr.walls)
    _not_blank(tmp_path / "xdmf.png")
