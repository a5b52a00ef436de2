"""Show a `simshear export --to vtp` collection in ParaView: disks to scale, contacts coloured by fn.

    pvpython scripts/paraview_specimen.py DIR/RUN.pvd [--frame K] [--screenshot OUT.png]

Without --screenshot it opens an interactive ParaView render window (needs a display); with it, it
writes OUT.png and exits (add --force-offscreen-rendering after pvpython, and run it under xvfb-run
where there is no X display: Debian's pvpython renders through GLX only). In the ParaView GUI the same
settings are: Extract Block "particles", representation Point Gaussian, Scale By Array `radius`, Use
Scale Function off, Gaussian Radius 1, Shader Preset "Plain circle"; Extract Block "contacts" and
"walls", colour by `fn`.
"""

import argparse

from paraview.simple import (
    ColorBy,
    ExtractBlock,
    GetActiveViewOrCreate,
    GetColorTransferFunction,
    Interact,
    PVDReader,
    Render,
    ResetCamera,
    SaveScreenshot,
    Show,
)

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("pvd")
parser.add_argument("--frame", type=int, default=-1, help="frame index (negative from the end)")
parser.add_argument("--screenshot", help="write this PNG and exit")
args = parser.parse_args()

reader = PVDReader(FileName=args.pvd)
reader.UpdatePipelineInformation()
times = list(reader.TimestepValues)
view = GetActiveViewOrCreate("RenderView")
view.ViewTime = times[args.frame]
view.InteractionMode = "2D"
particles = ExtractBlock(Input=reader, Selectors=["/Root/particles"])
network = ExtractBlock(Input=reader, Selectors=["/Root/contacts", "/Root/walls"])
disks = Show(particles, view)
disks.SetRepresentationType("Point Gaussian")
# the radius array is the disk radius in m: scale by it as it is, not through a transfer function
disks.ScaleByArray = 1
disks.SetScaleArray = ["POINTS", "radius"]
disks.UseScaleFunction = 0
disks.GaussianRadius = 1.0
disks.ShaderPreset = "Plain circle"
disks.AmbientColor = disks.DiffuseColor = [0.85, 0.85, 0.85]
lines = Show(network, view)
ColorBy(lines, ("CELLS", "fn"))
GetColorTransferFunction("fn").ApplyPreset("Inferno (matplotlib)", True)
lines.LineWidth = 2.0
lines.SetScalarBarVisibility(view, True)
ResetCamera(view)
Render(view)
if args.screenshot:
    SaveScreenshot(args.screenshot, view, ImageResolution=[800, 640])
    print(f"wrote {args.screenshot} (t = {times[args.frame]:.4g} s)")
else:
    Interact(view)
