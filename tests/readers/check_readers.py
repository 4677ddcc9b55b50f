"""Open grainbox's snapshots with the readers users have: h5py and pyh5md (the H5MD run file),
OVITO (extended XYZ and LAMMPS dump), VTK's own legacy reader (vtkPolyDataReader, the code
ParaView opens .vtk files with).

Run by tests/snapshots.rs:  python3 check_readers.py RUN.h5 XYZ_DIR DUMP_DIR VTK_DIR
Exit 0: every check passed; 77: a reader module is missing (the test decides whether that is
allowed); anything else: a check failed, with the reason on stderr.
"""

import glob
import os
import sys

try:
    import h5py
    import numpy as np
    import pyh5md
    import vtk
    from ovito.io import import_file
    from vtk.util.numpy_support import vtk_to_numpy
except ImportError as e:  # the Rust test skips, or fails under GRAINBOX_REQUIRE_PY_READERS=1
    print(f"missing reader: {e}", file=sys.stderr)
    sys.exit(77)

run, xyz_dir, dump_dir, vtk_dir = (os.path.abspath(a) for a in sys.argv[1:5])


def check(cond, what):
    if not cond:
        print(f"FAILED: {what}", file=sys.stderr)
        sys.exit(1)


# --- h5py: the H5MD 1.1 structure -------------------------------------------------------------
with h5py.File(run, "r") as f:
    check(list(f["h5md"].attrs["version"]) == [1, 1], "h5md version 1.1")
    check(f["h5md/creator"].attrs["name"] == "grainbox", "creator name")
    check(len(f["h5md/creator"].attrs["version"]) > 0, "creator version")
    check(len(f["h5md/author"].attrs["name"]) > 0, "author name")
    box = f["particles/disks/box"]
    check(int(box.attrs["dimension"]) == 2, "box dimension 2")
    check([str(b) for b in box.attrs["boundary"]] == ["periodic", "none"], "box boundary")
    edges = box["edges"][()]
    check(edges.shape == (2,) and box["edges"].attrs["unit"] == "cm", "box edges [W, H] in cm")
    width = float(edges[0])
    pos_h5 = f["particles/disks/position/value"][()]
    radius_h5 = f["particles/disks/radius"][()]
    steps_h5 = f["particles/disks/position/step"][()]
    frames, n = pos_h5.shape[0], pos_h5.shape[1]
    check(pos_h5.shape == (frames, n, 2), "position [frame, disk, 2]")
    check(np.all((pos_h5[:, :, 0] >= 0) & (pos_h5[:, :, 0] < width)), "x wrapped into [0, W)")

# --- pyh5md: every element, its kind, shape and unit ------------------------------------------
f = pyh5md.File(run, "r")
disks = f.particles_group("disks")
expected = {
    "position": ("TimeElement", (frames, n, 2), "cm"),
    "velocity": ("TimeElement", (frames, n, 2), "cm s-1"),
    "angular_velocity": ("TimeElement", (frames, n), "rad s-1"),
    "radius": ("FixedElement", (n,), "cm"),
    "mass": ("FixedElement", (n,), "g"),
    "id": ("FixedElement", (n,), None),
}
for name, (kind, shape, unit) in expected.items():
    e = pyh5md.element(disks, name)
    check(type(e).__name__ == kind, f"{name} is a {kind}, not {type(e).__name__}")
    check(e.value.shape == shape, f"{name} shape {e.value.shape}, expected {shape}")
    if unit is not None:
        check(e.value.attrs["unit"] == unit, f"{name} unit {e.value.attrs['unit']!r}")
    if kind == "TimeElement":
        check(len(e.step) == frames and len(e.time) == frames, f"{name} step and time per frame")
        check(e.time.attrs["unit"] == "s", f"{name} time in s")
        check(np.all(np.diff(e.step[()]) > 0), f"{name} steps increase")
ids = pyh5md.element(disks, "id").value[()]
check(list(ids) == list(range(n)), "ids 0..N-1 in order")
for name, unit in [("bottom_plate", "cm"), ("top_plate", "cm"), ("drive_phase", "rad")]:
    e = pyh5md.element(f["observables"], name)
    check(type(e).__name__ == "TimeElement" and e.value.shape == (frames,), f"/observables/{name}")
    check(e.value.attrs["unit"] == unit, f"/observables/{name} unit")
gap = pyh5md.element(f["observables"], "top_plate").value[()] - pyh5md.element(
    f["observables"], "bottom_plate"
).value[()]
check(np.allclose(gap, edges[1], rtol=1e-12), "top - bottom plate = box edge H")
f.close()


# --- OVITO: extended XYZ and the LAMMPS dump --------------------------------------------------
def frame_of(path):
    """The snapshot index a file holds, from its name <stem>_<index>.<ext>."""
    return int(os.path.basename(path).rsplit("_", 1)[1].split(".")[0])


for pattern in [os.path.join(xyz_dir, "*.xyz"), os.path.join(dump_dir, "*.dump")]:
    files = sorted(glob.glob(pattern))
    check(len(files) >= 2, f"{pattern}: files to read")
    # OVITO's sequence wildcard stands for the frame number: <stem>_*.<ext>.
    stem = os.path.basename(files[0]).rsplit("_", 1)[0]
    pipeline = import_file(os.path.join(os.path.dirname(files[0]), stem + "_*" + os.path.splitext(files[0])[1]))
    check(pipeline.source.num_frames == len(files), f"{pattern}: OVITO sees {pipeline.source.num_frames} frames")
    for k in range(pipeline.source.num_frames):
        data = pipeline.compute(k)
        src = data.attributes["SourceFile"]
        i = frame_of(src)
        p = data.particles
        check(p.count == n, f"{src}: {p.count} particles, expected {n}")
        order = np.argsort(np.asarray(p["Particle Identifier"]))
        r = np.asarray(p["Radius"])[order]
        xy = np.asarray(p.positions)[order][:, :2]
        check(np.max(np.abs(r - radius_h5)) < 1e-6, f"{src}: radii")
        check(np.max(np.abs(xy - pos_h5[i])) < 1e-6, f"{src}: positions")
        check(data.cell.pbc[0] and not data.cell.pbc[1], f"{src}: periodic in x only")
        check(abs(data.cell[0, 0] - width) < 1e-9, f"{src}: cell width")
        if "Timestep" in data.attributes:
            check(int(data.attributes["Timestep"]) == int(steps_h5[i]), f"{src}: timestep")

# --- VTK: legacy polydata as ParaView reads it --------------------------------------------------
files = sorted(glob.glob(os.path.join(vtk_dir, "*.vtk")))
check(len(files) >= 2, "vtk files to read")
for path in files:
    reader = vtk.vtkPolyDataReader()
    reader.SetFileName(path)
    # As ParaView's legacy reader does: every array, not only the first SCALARS block.
    reader.ReadAllScalarsOn()
    reader.ReadAllVectorsOn()
    reader.Update()
    check(reader.IsFilePolyData() == 1, f"{path}: polydata")
    poly = reader.GetOutput()
    i = frame_of(path)
    check(poly.GetNumberOfPoints() == n and poly.GetNumberOfVerts() == n, f"{path}: {n} vertices")
    pts = vtk_to_numpy(poly.GetPoints().GetData())
    check(np.max(np.abs(pts[:, :2] - pos_h5[i])) < 1e-6, f"{path}: positions")
    pd = poly.GetPointData()
    check(np.max(np.abs(vtk_to_numpy(pd.GetArray("radius")) - radius_h5)) < 1e-6, f"{path}: radius")
    check(vtk_to_numpy(pd.GetArray("velocity")).shape == (n, 3), f"{path}: velocity vectors")
    check(pd.GetArray("omega_z") is not None, f"{path}: omega_z")

print(f"readers ok: {frames} frames of {n} disks (h5py, pyh5md, OVITO xyz and dump, VTK polydata)")
