"""Regenerates 006_mustard_bottle_partial.pcd from 006_mustard_bottle.ply (YCB, CC BY 4.0).

A crude single-view partial: the mesh vertices on the side of the bottle that faces a camera on
the +x/+y diagonal (half-space through the centroid), as a PCN-style binary PCD (x y z float32).
Run with any Python that has numpy:  python examples/data/make_partial.py
"""
import pathlib

import numpy as np

here = pathlib.Path(__file__).parent
raw = (here / "006_mustard_bottle.ply").read_bytes()
end = raw.index(b"end_header\n") + len(b"end_header\n")
header = raw[:end].decode("ascii").splitlines()
n = next(int(line.split()[2]) for line in header if line.startswith("element vertex"))
assert "property float x" in header and "property float z" in header
xyz = np.frombuffer(raw, dtype="<f4", count=3 * n, offset=end).reshape(n, 3)

view = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
partial = xyz[(xyz - xyz.mean(0)) @ view > 0.0].astype("<f4")
m = len(partial)
head = (
    "# .PCD v0.7 - Point Cloud Data file format\n"
    "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
    f"WIDTH {m}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {m}\nDATA binary\n"
)
(here / "006_mustard_bottle_partial.pcd").write_bytes(head.encode("ascii") + partial.tobytes())
print(f"{m} of {n} vertices")
