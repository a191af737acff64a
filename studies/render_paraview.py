"""Render the last snapshot of a run's ``fields.pvd`` with ParaView.

Run with ParaView's batch interpreter (not plain ``python``)::

    xvfb-run -a pvbatch studies/render_paraview.py RUN_DIR \
        [--out PNG] [--array von_mises] [--warp displacement] [--scale 100] [--view 2d|3d|base] [--time T]

The script opens ``RUN_DIR/fields.pvd``, goes to its last time step, warps
the mesh by the displacement vector (``--warp``, times ``--scale``; pass
``--warp none`` to skip), colours it by a point or cell array (``--array``;
vectors are coloured by magnitude) with a colour bar, draws the undeformed
outline in grey for reference and saves a 1600x600 PNG (default
``RUN_DIR/plots/paraview_last.png``).  ``--view 3d`` and ``--view base`` frame a 3D run (hexahedra)
obliquely or from below (its base, with ``--array slip_rate`` or ``base_state``); ``--time T`` takes
the snapshot nearest to T instead of the last.
"""

import argparse
import os
import sys

import paraview.simple
from paraview.simple import *  # noqa: F401,F403  (ParaView's scripting API)


def parse_args(argv):
    """Parse the command line (``argv`` without the program name)."""
    ap = argparse.ArgumentParser(
        prog="pvbatch studies/render_paraview.py",
        description="Render the last time step of RUN_DIR/fields.pvd to a PNG.",
    )
    ap.add_argument("run_dir", help="run folder containing fields.pvd")
    ap.add_argument("--out", default=None,
                    help="output PNG (default RUN_DIR/plots/paraview_last.png)")
    ap.add_argument("--array", default="von_mises",
                    help="point or cell array to colour by (default von_mises)")
    ap.add_argument("--warp", default="displacement",
                    help="point vector array to warp by, or 'none' (default displacement)")
    ap.add_argument("--scale", type=float, default=100.0,
                    help="warp scale factor (default 100)")
    ap.add_argument("--pvd", default="fields.pvd",
                    help="collection file inside RUN_DIR (default fields.pvd)")
    ap.add_argument("--view", choices=("2d", "3d", "base"), default="2d",
                    help="2d: the x-z plane of a 2D run (default); 3d: a 3D run seen obliquely from the "
                         "trailing side; base: a 3D run's base (z = 0) seen from below")
    ap.add_argument("--time", default="last",
                    help="the snapshot: 'last' (default) or a time, the nearest snapshot is taken")
    ap.add_argument("--size", type=int, nargs=2, default=(1600, 600),
                    metavar=("W", "H"), help="image size in pixels (default 1600 600)")
    return ap.parse_args(argv)


def _array_info(source, name):
    """Return (association, n_components) of array ``name`` on ``source``, or None."""
    for assoc, arrays in (("POINTS", source.PointData), ("CELLS", source.CellData)):
        if name in arrays.keys():
            return assoc, arrays[name].GetNumberOfComponents()
    return None


def main(argv):
    args = parse_args(argv)
    pvd = os.path.join(args.run_dir, args.pvd)
    if not os.path.isfile(pvd):
        sys.exit(f"error: {pvd} not found")
    out = args.out or os.path.join(args.run_dir, "plots", "paraview_last.png")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)

    reader = PVDReader(registrationName=os.path.basename(pvd), FileName=pvd)
    reader.UpdatePipelineInformation()
    times = list(reader.TimestepValues) if reader.TimestepValues else [0.0]
    t_last = times[-1]
    if args.time != "last":
        try:
            want = float(args.time)
        except ValueError:
            sys.exit(f"error: --time must be 'last' or a number, got {args.time!r}")
        t_last = min(times, key=lambda t: abs(t - want))

    scene = GetAnimationScene()
    scene.UpdateAnimationUsingDataTimeSteps()
    scene.AnimationTime = t_last
    reader.UpdatePipeline(t_last)

    point_names = list(reader.PointData.keys())
    cell_names = list(reader.CellData.keys())
    print(f"{pvd}: {len(times)} time step(s), last t = {t_last!r}")
    print(f"  point arrays: {point_names}")
    print(f"  cell arrays:  {cell_names}")

    view = CreateView("RenderView")
    view.ViewSize = list(args.size)
    view.ViewTime = t_last
    view.OrientationAxesVisibility = 0
    view.Background = [1.0, 1.0, 1.0]
    try:  # ParaView >= 5.10 uses a palette unless told otherwise
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass

    shown = reader
    if args.warp.lower() != "none":
        info = _array_info(reader, args.warp)
        if info is None or info[0] != "POINTS":
            print(f"  warning: no point array '{args.warp}', not warping")
        else:
            shown = WarpByVector(registrationName="warp", Input=reader)
            shown.Vectors = ["POINTS", args.warp]
            shown.ScaleFactor = args.scale
            shown.UpdatePipeline(t_last)

    # undeformed outline for reference
    ref = Show(reader, view)
    ref.Representation = "Feature Edges" if args.warp.lower() != "none" else "Outline"
    ref.ColorArrayName = ["POINTS", ""]
    ref.AmbientColor = ref.DiffuseColor = [0.55, 0.55, 0.55]
    ref.LineWidth = 1.5

    display = Show(shown, view)
    display.Representation = "Surface With Edges"
    display.EdgeColor = [0.15, 0.15, 0.15]

    info = _array_info(shown, args.array)
    if info is None:
        print(f"  warning: no point or cell array '{args.array}', solid colour")
        display.ColorArrayName = ["POINTS", ""]
    else:
        assoc, ncomp = info
        if ncomp > 1:
            ColorBy(display, (assoc, args.array, "Magnitude"))
        else:
            ColorBy(display, (assoc, args.array))
        display.RescaleTransferFunctionToDataRange(False, True)
        display.SetScalarBarVisibility(view, True)
        lut = GetColorTransferFunction(args.array)
        bar = GetScalarBar(lut, view)
        bar.Title = args.array + (" (magnitude)" if ncomp > 1 else "")
        bar.ComponentTitle = ""
        bar.TitleColor = bar.LabelColor = [0.0, 0.0, 0.0]
        bar.WindowLocation = "Any Location"
        bar.Orientation = "Vertical"
        bar.Position = [0.90, 0.12]
        bar.ScalarBarLength = 0.76
        print(f"  colouring by {assoc.lower()} array '{args.array}' ({ncomp} component(s)), "
              f"range {lut.RGBPoints[0]:.4g} .. {lut.RGBPoints[-4]:.4g}")

    if args.view != "2d":
        _camera_3d(view, reader, args.view)
        _title_and_save(view, shown, reader, args, t_last, out)
        return

    # 2-D camera looking at the x-z plane (the mesh lies in the VTK x-y plane)
    view.InteractionMode = "2D"
    view.CameraViewUp = [0.0, 1.0, 0.0]
    # frame the union of the undeformed and deformed meshes tightly
    b0 = reader.GetDataInformation().GetBounds()
    shown.UpdatePipeline(t_last)
    b1 = shown.GetDataInformation().GetBounds()
    print(f"  bounds: undeformed {tuple(round(v, 6) for v in b0)}, shown {tuple(round(v, 6) for v in b1)}")
    xmin, xmax = min(b0[0], b1[0]), max(b0[1], b1[1])
    ymin, ymax = min(b0[2], b1[2]), max(b0[3], b1[3])
    cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
    # leave the right ~15 % of the image for the colour bar
    aspect = 0.82 * args.size[0] / args.size[1]
    half_h = max(0.5 * (ymax - ymin), 0.5 * (xmax - xmin) / aspect, 1e-12)
    view.CameraFocalPoint = [cx + 0.08 * half_h * args.size[0] / args.size[1], cy, 0.0]
    view.CameraPosition = [view.CameraFocalPoint[0], cy, 1.0 + 10.0 * half_h]
    view.CameraParallelProjection = 1
    view.CameraParallelScale = 1.2 * half_h

    _title_and_save(view, shown, reader, args, t_last, out)


def _camera_3d(view, reader, which):
    """A perspective camera on a 3D block (x along the push, z up): ``3d`` from the trailing side,
    above and to the front; ``base`` from below, x up the image."""
    b = reader.GetDataInformation().GetBounds()
    c = [0.5 * (b[0] + b[1]), 0.5 * (b[2] + b[3]), 0.5 * (b[4] + b[5])]
    size = max(b[1] - b[0], b[3] - b[2], b[5] - b[4], 1e-12)
    view.InteractionMode = "3D"
    view.CameraParallelProjection = 0
    view.CameraFocalPoint = c
    if which == "base":
        view.CameraPosition = [c[0], c[1], b[4] - 2.2 * size]
        view.CameraViewUp = [1.0, 0.0, 0.0]
    else:
        view.CameraPosition = [c[0] - 1.6 * size, c[1] - 1.9 * size, c[2] + 1.3 * size]
        view.CameraViewUp = [0.0, 0.0, 1.0]
    view.OrientationAxesVisibility = 1


def _title_and_save(view, shown, reader, args, t_last, out):
    text = Text(registrationName="title")
    warp_txt = f", warp '{args.warp}' x{args.scale:g}" if shown is not reader else ""
    text.Text = f"t = {t_last:.6g}{warp_txt}"
    tdisp = Show(text, view)
    tdisp.Color = [0.0, 0.0, 0.0]
    tdisp.FontSize = 14
    tdisp.WindowLocation = "Upper Left Corner"

    # a first Render() from paraview.simple would reset our camera
    paraview.simple._DisableFirstRenderCameraReset()
    Render(view)
    SaveScreenshot(out, view, ImageResolution=list(args.size))
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
