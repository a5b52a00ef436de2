"""Run by ParaView's pvpython (not by pytest): open an export, report what ParaView read, screenshot it.

    pvpython --force-offscreen-rendering pv_probe.py FILE READER SHOT.png

READER: "pvd" (PVDReader) or "xdmf" (XDMFReader, the Xdmf2 reader: ParaView 5.11's Xdmf3 readers
crash on HyperSlab data items). Prints one line "PROBE {json}" with the time steps and, per block at
the first time step, its class, point and cell counts and point/cell array names.
"""

import json
import sys

from paraview import servermanager as sm
from paraview.simple import (
    GetActiveViewOrCreate,
    PVDReader,
    Render,
    ResetCamera,
    SaveScreenshot,
    Show,
    XDMFReader,
)

path, kind, shot = sys.argv[1:4]
reader = PVDReader(FileName=path) if kind == "pvd" else XDMFReader(FileNames=[path])
reader.UpdatePipelineInformation()
times = list(reader.TimestepValues)
reader.UpdatePipeline(times[0])
data = sm.Fetch(reader)
blocks = {}
it = data.NewIterator()
it.InitTraversal()
while not it.IsDoneWithTraversal():
    b = it.GetCurrentDataObject()
    meta = it.GetCurrentMetaData()
    name = meta.Get(data.NAME()) if meta is not None and meta.Has(data.NAME()) else str(len(blocks))
    pd, cd = b.GetPointData(), b.GetCellData()
    blocks[name] = {
        "class": b.GetClassName(),
        "points": b.GetNumberOfPoints(),
        "cells": b.GetNumberOfCells(),
        "point_arrays": [pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())],
        "cell_arrays": [cd.GetArrayName(i) for i in range(cd.GetNumberOfArrays())],
    }
    it.GoToNextItem()
view = GetActiveViewOrCreate("RenderView")
Show(reader, view)
ResetCamera(view)
Render(view)
SaveScreenshot(shot, view, ImageResolution=[400, 300])
print("PROBE " + json.dumps({"times": times, "blocks": blocks}), flush=True)
