"""Exports for ParaView and OVITO (simshear.io.export), read back with the format's own library (gsd,
vtk) or, for XDMF, by following its HyperSlab selections into the run file; and the one-line errors of
`simshear export`. The real viewers read the same files in tests/test_readers.py."""

from __future__ import annotations

import importlib.util
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import ROOT, simshear

from simshear.cli import main
from simshear.io import export as export_module
from simshear.io.export import export_run, gsd_box
from simshear.io.hdf5 import RunWriter, read_run
from simshear.scenes.facts import device_cell

HAS_GSD = importlib.util.find_spec("gsd") is not None
HAS_VTK = importlib.util.find_spec("vtk") is not None
FLOAT32 = 1e-7  # m: a position of at most 0.3 m in float32 (GSD stores single precision)


def _slab(item: ET.Element, base: Path) -> np.ndarray:
    """Evaluate an XDMF DataItem (HDF or HyperSlab of an HDF item) as a reader would."""
    if item.get("ItemType") == "HyperSlab":
        sel, ref = list(item)
        v = np.array(sel.text.split(), dtype=np.int64).reshape(3, -1)
        data = _slab(ref, base)
        index = tuple(slice(s, s + c * st, st) for s, st, c in zip(v[0], v[1], v[2], strict=True))
        out = data[index]
        assert list(out.shape) == [int(d) for d in item.get("Dimensions").split()]
        return out
    assert item.get("Format") == "HDF"
    file, path = item.text.strip().split(":", 1)
    with h5py.File(base / file, "r") as f:
        ds = f[path]
        assert list(ds.shape) == [int(d) for d in item.get("Dimensions").split()]
        return ds[()]


def test_xdmf_points_into_the_run_file_frame_by_frame(tiny_run, tmp_path):
    run = read_run(tiny_run)
    res = export_run(run, "xdmf", tmp_path / "x")
    assert [p.suffix for p in res.paths] == [".xmf"]
    assert sorted(p.name for p in (tmp_path / "x").iterdir()) == ["tiny.xmf"]  # nothing copied
    root = ET.parse(res.paths[0]).getroot()
    colls = {g.get("Name"): g for g in root.find("Domain")}
    assert set(colls) == {"particles", "contacts", "walls"}
    base = res.paths[0].parent
    grids = list(colls["particles"])
    assert len(grids) == run.n_frames
    for k, g in enumerate(grids):
        fr = run.frame(k)
        assert float(g.find("Time").get("Value")) == fr.time
        xy = _slab(g.find("Geometry/DataItem"), base).reshape(-1, 2)
        np.testing.assert_array_equal(xy, fr.particles["position"])
        attrs = {a.get("Name"): _slab(a.find("DataItem"), base) for a in g.findall("Attribute")}
        np.testing.assert_array_equal(attrs["radius"].ravel(), fr.particles["radius"])
        np.testing.assert_array_equal(attrs["velocity"].reshape(-1, 2), fr.particles["velocity"])
        np.testing.assert_array_equal(attrs["angular_velocity"].ravel(), fr.particles["angular_velocity"])
    for g in colls["contacts"]:
        k = int(g.get("Name").rsplit("_", 1)[1])
        c = run.frame(k).contacts
        np.testing.assert_array_equal(_slab(g.find("Geometry/DataItem"), base), c["point"])
        fn = _slab(g.find("Attribute[@Name='fn']/DataItem"), base)
        np.testing.assert_array_equal(fn, c["fn"])
    w = colls["walls"][-1]
    np.testing.assert_array_equal(
        _slab(w.find("Geometry/DataItem"), base).reshape(-1, 2, 2), run.frame(run.n_frames - 1).walls
    )


@pytest.mark.skipif(not HAS_GSD, reason="gsd not installed (pip install 'simshear[export]')")
def test_gsd_holds_diameters_positions_in_the_specimen_box_and_contacts_as_bonds(tiny_run, tmp_path):
    import gsd.hoomd

    run = read_run(tiny_run)
    res = export_run(run, "gsd", tmp_path / "g")
    with gsd.hoomd.open(res.paths[0], "r") as traj:
        assert len(traj) == run.n_frames
        for k in (0, run.n_frames - 1):
            s = traj[k]
            fr = run.frame(k)
            box, centre = gsd_box(run, fr)
            corners = device_cell(fr.walls, run.config)
            assert s.configuration.dimensions == 2 and s.configuration.step == fr.step
            np.testing.assert_allclose(s.configuration.box, box, rtol=1e-6)
            np.testing.assert_allclose(centre, corners.mean(axis=0))
            np.testing.assert_allclose(s.particles.diameter, 2 * fr.particles["radius"], rtol=1e-6)
            np.testing.assert_allclose(
                s.particles.position[:, :2] + centre, fr.particles["position"], atol=FLOAT32
            )
            # every centre inside the sheared box: fractional coordinates in [-1/2, 1/2]
            lx, ly, _, xy = box[:4]
            p = s.particles.position
            fy = p[:, 1] / ly
            fx = (p[:, 0] - xy * p[:, 1]) / lx
            assert np.all(np.abs(fx) <= 0.5) and np.all(np.abs(fy) <= 0.5)
            pp = fr.contacts["j"] >= 0
            assert s.bonds.N == int(pp.sum())
            np.testing.assert_array_equal(
                s.bonds.group, np.column_stack([fr.contacts["i"][pp], fr.contacts["j"][pp]])
            )
            np.testing.assert_allclose(s.log["bonds/fn"], fr.contacts["fn"][pp], rtol=1e-6)


@pytest.mark.skipif(not HAS_VTK, reason="vtk not installed (pip install 'simshear[export]')")
def test_vtp_and_pvd_read_back_with_vtk(tiny_run, tmp_path):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    run = read_run(tiny_run)
    res = export_run(run, "vtp", tmp_path / "v")
    pvd = ET.parse(res.paths[0]).getroot()
    ds = pvd.findall("Collection/DataSet")
    assert len(ds) == 3 * run.n_frames
    assert sorted({float(d.get("timestep")) for d in ds}) == sorted(
        run.frame(k).time for k in range(run.n_frames)
    )

    def read(name):
        r = vtkXMLPolyDataReader()
        r.SetFileName(str(tmp_path / "v" / name))
        r.Update()
        return r.GetOutput()

    k = 2
    fr = run.frame(k)
    p = read(f"particles_{k:04d}.vtp")
    n = len(fr.particles["radius"])
    assert p.GetNumberOfPoints() == n and p.GetNumberOfVerts() == n
    np.testing.assert_array_equal(vtk_to_numpy(p.GetPoints().GetData())[:, :2], fr.particles["position"])
    np.testing.assert_array_equal(vtk_to_numpy(p.GetPointData().GetArray("radius")), fr.particles["radius"])
    np.testing.assert_array_equal(
        vtk_to_numpy(p.GetPointData().GetArray("v"))[:, :2], fr.particles["velocity"]
    )
    np.testing.assert_array_equal(
        vtk_to_numpy(p.GetPointData().GetArray("omega"))[:, 2], fr.particles["angular_velocity"]
    )
    # the arrays the module's docstring names for the particles are the ones written (issue 20: it
    # named velocity and angular_velocity)
    doc = export_module.__doc__
    named = re.findall(r"``(\w+)``", doc[doc.index("point data") : doc.index("contacts_KKKK")])
    written = {p.GetPointData().GetArrayName(i) for i in range(p.GetPointData().GetNumberOfArrays())}
    assert named and set(named) == written, (named, written)
    c = read(f"contacts_{k:04d}.vtp")
    m = len(fr.contacts["i"])
    assert c.GetNumberOfLines() == m
    cd = c.GetCellData()
    np.testing.assert_array_equal(vtk_to_numpy(cd.GetArray("fn")), fr.contacts["fn"])
    np.testing.assert_array_equal(vtk_to_numpy(cd.GetArray("ft")), fr.contacts["ft"])
    # force = fn n + ft t with t = n rotated by +90 deg: its projections give fn and ft back
    f = vtk_to_numpy(cd.GetArray("force"))[:, :2]
    nrm = fr.contacts["normal"]
    np.testing.assert_allclose(np.sum(f * nrm, axis=1), fr.contacts["fn"], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(f[:, 1] * nrm[:, 0] - f[:, 0] * nrm[:, 1], fr.contacts["ft"], atol=1e-9)
    pts = vtk_to_numpy(c.GetPoints().GetData())[:, :2]
    np.testing.assert_array_equal(pts[0::2], fr.particles["position"][fr.contacts["i"]])
    w = read(f"walls_{k:04d}.vtp")
    assert w.GetNumberOfLines() == len(fr.walls)
    np.testing.assert_array_equal(vtk_to_numpy(w.GetPoints().GetData())[:, :2].reshape(-1, 2, 2), fr.walls)


def _cli(*args):
    return simshear(*args)  # in this process: the exit code and messages of the command line


def test_export_bad_input_is_one_line(tiny_run, tmp_path):
    r = _cli("export", tiny_run, "--to", "obj", "-o", tmp_path)
    # --to is a choice of the command line: typer refuses it, naming the allowed values, in a few lines
    assert r.returncode == 2 and "'obj' is not one of 'vtp', 'xdmf', 'gsd'" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) <= 4
    empty = tmp_path / "empty.h5"
    RunWriter.create(empty, (ROOT / "configs/tiny.yaml").read_text(), "simple_shear")
    r = _cli("export", empty, "--to", "xdmf", "-o", tmp_path / "e")
    assert r.returncode == 4 and "no frames" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = _cli("export", tmp_path / "missing.h5", "--to", "xdmf")
    assert r.returncode == 4 and "no such file" in r.stderr


@pytest.mark.parametrize("fmt, module, package", [("gsd", "gsd", "gsd"), ("vtp", "vtk", "vtk")])
def test_export_without_its_library_names_the_pip_install(
    tiny_run, tmp_path, monkeypatch, capsys, fmt, module, package
):
    monkeypatch.setitem(sys.modules, module, None)  # import now raises ImportError
    assert main(["export", str(tiny_run), "--to", fmt, "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"pip install 'simshear[export]' (or pip install {package})" in err
    assert "make install-extras (from a clone)" in err
    assert len(err.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())  # refused before writing anything
