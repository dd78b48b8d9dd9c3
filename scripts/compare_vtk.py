#!/usr/bin/env python3
"""ivr against VTK's CPU ray caster on the same scene (#16).

    scripts/compare_vtk.py [--volume RAW --dims X,Y,Z] [--size W] [--view AZ,EL]
                           [--step S] [--shading on|off] [--tf PRESET] [--repeat R] [--rounds K]
                           [--threads T] [--ivr PATH] [--isa ISA] [--plan PLAN] [--keep DIR]

Renders one raw u8 volume with the same transfer function, camera and step
twice: with `ivr render` and with VTK's vtkFixedPointVolumeRayCastMapper
(PyPI `vtk`, offscreen), in turn for --rounds rounds. Prints both median
frame times (over R frames, then over the rounds), the median of the
rounds' ratios with each round's, the CPU model, and the SSIM and PSNR
between the two images (`ivr compare`). Without --volume it renders the shipped hipip (data/).

The scene is ivr's (kernel/src/camera.rs): orthographic, focal point at the
box centre C, eye at C + 3R·d with d = (cos el cos az, cos el sin az,
sin el), view-up +Z, half image height R (R = half the box diagonal);
voxel i at i·spacing (spacing 1 here). The transfer function is ivr's
256-entry table (`ivr tf NAME` prints it) written to a file both read: VTK gets the same entries as
its colour and opacity points, at unit opacity distance 1 voxel, so both
correct opacity for the step the same way. Shading: ivr's headlight Phong
(ambient 0.3, diffuse 0.6, specular 0.3, power 10, kernel/src/shade.rs);
VTK's shading model is not the same, so compare images with --shading off
(SSIM ≥ 0.95 is the target) and frame times with it on.

Needs: `pip install vtk numpy`; ivr built (`cargo build --release`).
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def ivr_table(ivr, tf):
    """ivr's 256-entry table of a preset or file (`ivr tf`)."""
    out = subprocess.run([ivr, "tf", tf], check=True, capture_output=True, text=True).stdout
    rows = [tuple(float(v) for v in re.split(r"[,\s]+", l.strip())) for l in out.splitlines()
            if l.strip() and not l.startswith("#")]
    if len(rows) != 256:
        sys.exit(f"ivr tf {tf}: {len(rows)} rows, want 256")
    return rows


def median(v):
    v = sorted(v)
    return v[len(v) // 2]


def render_vtk(a, table, dims, png):
    import vtk
    from vtk.util import numpy_support
    import numpy as np

    data = np.fromfile(a.volume, dtype=np.uint8)
    if data.size != dims[0] * dims[1] * dims[2]:
        sys.exit(f"{a.volume}: {data.size} bytes, want {dims[0] * dims[1] * dims[2]}")
    img = vtk.vtkImageData()
    img.SetDimensions(*dims)
    img.SetSpacing(1, 1, 1)
    img.SetOrigin(0, 0, 0)
    arr = numpy_support.numpy_to_vtk(data, deep=True, array_type=vtk.VTK_UNSIGNED_CHAR)
    img.GetPointData().SetScalars(arr)
    ctf = vtk.vtkColorTransferFunction()
    otf = vtk.vtkPiecewiseFunction()
    for i, (r, g, b, al) in enumerate(table):
        ctf.AddRGBPoint(i, r, g, b)
        otf.AddPoint(i, al)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetInterpolationTypeToLinear()
    prop.SetScalarOpacityUnitDistance(1.0)
    if a.shading == "on":
        prop.ShadeOn()
        prop.SetAmbient(0.3)
        prop.SetDiffuse(0.6)
        prop.SetSpecular(0.3)
        prop.SetSpecularPower(10.0)
    else:
        prop.ShadeOff()
    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetSampleDistance(a.step)
    mapper.SetImageSampleDistance(1.0)
    mapper.SetNumberOfThreads(a.threads)
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    ren = vtk.vtkRenderer()
    ren.SetBackground(0, 0, 0)
    ren.AddVolume(volume)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(a.size, a.size)
    win.AddRenderer(ren)
    # ivr's camera (kernel/src/camera.rs).
    import math

    hi = [d - 1 for d in dims]
    c = [h / 2 for h in hi]
    r = 0.5 * math.sqrt(sum(h * h for h in hi))
    az, el = (math.radians(v) for v in a.view)
    d = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
    cam = ren.GetActiveCamera()
    cam.ParallelProjectionOn()
    cam.SetFocalPoint(*c)
    cam.SetPosition(*(c[k] + 3 * r * d[k] for k in range(3)))
    cam.SetViewUp(0, 0, 1) if abs(a.view[1]) <= 89.9 else cam.SetViewUp(0, 1, 0)
    cam.SetParallelScale(r)
    ren.ResetCameraClippingRange()
    win.Render()  # warm-up: builds the mapper's tables
    times = []
    for _ in range(a.repeat):
        volume.Modified()
        t = time.perf_counter()
        win.Render()
        times.append(time.perf_counter() - t)
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.SetInputBufferTypeToRGB()
    grab.ReadFrontBufferOff()
    grab.Update()
    w = vtk.vtkPNGWriter()
    w.SetFileName(png)
    w.SetInputConnection(grab.GetOutputPort())
    w.Write()
    return median(times)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--volume", default=os.path.join(ROOT, "data", "hipip_68x68x68_uint8.raw"))
    p.add_argument("--dims", default="68,68,68")
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--view", default="30,20")
    p.add_argument("--step", type=float, default=0.5)
    p.add_argument("--shading", choices=["on", "off"], default="on")
    p.add_argument("--tf", default="hipip", help="an ivr preset or a 256-row r,g,b,a file")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--rounds", type=int, default=3,
                   help="ivr and VTK in turn this many times; the ratio is the median of the "
                        "rounds' ratios, so a drift of the machine falls on both")
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--ivr", default=os.path.join(ROOT, "target", "release", "ivr"))
    p.add_argument("--isa", help="ivr's --isa (default: the plan's, else best)")
    p.add_argument("--plan", help="an `ivr tune` plan for ivr to follow")
    p.add_argument("--normals", choices=["central", "cell"], default="central",
                   help="ivr's gradient estimator (cell: cheaper, changes pixels)")
    p.add_argument("--keep", help="keep both images in this folder")
    a = p.parse_args()
    a.view = [float(v) for v in a.view.split(",")]
    dims = [int(v) for v in a.dims.split(",")]
    table = ivr_table(a.ivr, a.tf)
    tmp = a.keep or tempfile.mkdtemp()
    os.makedirs(tmp, exist_ok=True)
    tf_file = os.path.join(tmp, "tf.txt")
    with open(tf_file, "w") as f:
        for e in table:
            f.write(",".join(f"{v:.9g}" for v in e) + "\n")
    ivr_png, vtk_png, stats = (os.path.join(tmp, n) for n in ("ivr.png", "vtk.png", "ivr.json"))
    cmd = [
        a.ivr, "render", "--volume", a.volume, "--dims", a.dims, "--tf", tf_file,
        "--size", f"{a.size},{a.size}", "--view", ",".join(str(v) for v in a.view),
        "--step", str(a.step), "--shading", a.shading, "--threads", str(a.threads),
        "--repeat", str(a.repeat), "--out", ivr_png, "--stats", stats,
        "--normals", a.normals,
    ] + (["--isa", a.isa] if a.isa else []) + (["--plan", a.plan] if a.plan else [])
    # --threads is given to both renderers, so it wins over a plan's.
    rounds = []
    for _ in range(max(a.rounds, 1)):
        subprocess.run(cmd, check=True, capture_output=True)
        st = json.load(open(stats))
        rounds.append((st["render_s_max"], render_vtk(a, table, dims, vtk_png)))
    med = lambda v: sorted(v)[len(v) // 2]
    t_ivr = med([r[0] for r in rounds])
    t_vtk = med([r[1] for r in rounds])
    ratios = [v / i for i, v in rounds]
    cmp = subprocess.run([a.ivr, "compare", ivr_png, vtk_png, "--json"], check=True,
                         capture_output=True, text=True)
    m = json.loads(cmp.stdout)
    name = os.path.basename(a.volume)
    print(f"cpu: {cpu_model()}; {a.threads} threads; {name} {a.dims} at {a.size}², view "
          f"{a.view[0]:g},{a.view[1]:g}, step {a.step}, shading {a.shading}, ivr normals {a.normals}")
    print("renderer,frame s,vs VTK")
    print(f"VTK {__import__('vtk').vtkVersion.GetVTKVersion()} vtkFixedPointVolumeRayCastMapper,{t_vtk:.3f},1.00")
    print(f"ivr ({st['gathers']}),{t_ivr:.3f},{med(ratios):.2f}")
    print(f"rounds {len(rounds)}: ratios " + " ".join(f"{r:.2f}" for r in ratios)
          + f" (median {med(ratios):.2f})")
    print(f"ssim {m['ssim']:.4f}, psnr {m['psnr_db'] if m['psnr_db'] is not None else 'inf'} dB, "
          f"max_abs {m['max_abs']}")


if __name__ == "__main__":
    main()
