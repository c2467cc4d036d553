#!/usr/bin/env python3
"""Regenerates the malformed mesh corpus in this folder (python3, standard library only).

Every file written here must make gascn's mesh readers return an error (never panic, never
allocate what a header claims, never hang). `crates/gascn-core/tests/malformed_mesh.rs` reads
them all and checks each message against `expected.txt`, which this script also writes: one
line per file, `NAME<TAB>PHRASE`, where PHRASE must appear in the error message (as must NAME).
The extension picks the reader.

    python3 tests/data/malformed_mesh/make_corpus.py
"""

import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
FILES = {}  # name -> (bytes, phrase)


def add(name, data, phrase):
    assert name not in FILES, name
    FILES[name] = (data if isinstance(data, bytes) else data.encode(), phrase)


TRI = "property float x\nproperty float y\nproperty float z\n"
FACE = "property list uchar int vertex_indices\n"


def ply_header(fmt, n_vertices, n_faces, face_props=FACE):
    return (f"ply\nformat {fmt} 1.0\nelement vertex {n_vertices}\n{TRI}"
            f"element face {n_faces}\n{face_props}end_header\n").encode()


def le_vertices(*coords):
    return struct.pack(f"<{len(coords)}f", *coords)


def le_face(*idx):
    return bytes([len(idx)]) + struct.pack(f"<{len(idx)}i", *idx)


TRIANGLE = le_vertices(0, 0, 0, 1, 0, 0, 0, 1, 0)

# ---- PLY ---------------------------------------------------------------------------------
add("ply_empty.ply", b"", "magic")
add("ply_truncated_faces.ply", ply_header("binary_little_endian", 3, 2) + TRIANGLE + le_face(0, 1, 2)
    + bytes([3]) + struct.pack("<i", 0), "truncated")
add("ply_face_count_larger_than_file.ply", ply_header("binary_little_endian", 3, 4_000_000_000) + TRIANGLE
    + le_face(0, 1, 2), "truncated")
add("ply_vertex_count_larger_than_file.ply", ply_header("binary_little_endian", 10**15, 1) + TRIANGLE,
    "truncated")
add("ply_face_index_out_of_range.ply", ply_header("binary_little_endian", 3, 1) + TRIANGLE
    + le_face(0, 1, 3), "out of range")
add("ply_face_index_negative.ply", ply_header("binary_little_endian", 3, 1) + TRIANGLE
    + le_face(0, -1, 2), "out of range")
add("ply_nan_vertex.ply", ply_header("binary_little_endian", 3, 1) + le_vertices(0, 0, 0, float("nan"), 0, 0, 0, 1, 0)
    + le_face(0, 1, 2), "non-finite")
add("ply_no_faces.ply", ply_header("binary_little_endian", 3, 0) + TRIANGLE, "no triangles")
add("ply_no_face_element.ply", f"ply\nformat ascii 1.0\nelement vertex 1\n{TRI}end_header\n0 0 0\n",
    "no `face` element")
add("ply_float_indices.ply", ply_header("ascii", 3, 1, "property list uchar float vertex_indices\n")
    + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "floats")
add("ply_ascii_garbage_index.ply", ply_header("ascii", 3, 1) + b"0 0 0\n1 0 0\n0 1 0\n3 0 one 2\n",
    "line 13")
add("ply_ascii_huge_list.ply", ply_header("ascii", 3, 1) + b"0 0 0\n1 0 0\n0 1 0\n255 0 1 2\n",
    "too few values")
add("ply_ascii_face_count_lies.ply", ply_header("ascii", 3, 10**12) + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    "truncated")
add("ply_list_length_lies.ply", ply_header("binary_little_endian", 3, 1) + TRIANGLE
    + bytes([200]) + struct.pack("<3i", 0, 1, 2), "truncated")
add("ply_degenerate_only.ply", ply_header("ascii", 3, 1) + b"0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n",
    "degenerate")

# ---- OFF ---------------------------------------------------------------------------------
OFF_TRI = "0 0 0\n1 0 0\n0 1 0\n"
add("off_empty.off", b"", "empty")
add("off_bad_counts.off", "OFF\n3 one 0\n" + OFF_TRI + "3 0 1 2\n", "line 2")
add("off_counts_larger_than_file.off", "OFF\n3000000000 1 0\n" + OFF_TRI + "3 0 1 2\n", "truncated")
add("off_garbage_vertex.off", "OFF\n3 1 0\n0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n", "`zero`")
add("off_negative_index.off", "OFF\n3 1 0\n" + OFF_TRI + "3 0 -1 2\n", "`-1`")
add("off_index_out_of_range.off", "OFF\n3 1 0\n" + OFF_TRI + "3 0 1 7\n", "line 6")
add("off_face_too_short.off", "OFF\n3 1 0\n" + OFF_TRI + "4 0 1 2\n", "declares 4 corners")
add("off_nan_vertex.off", "OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n", "line 4")
add("off_binary_garbage.off", bytes(range(256)) * 4, "line 1")

# ---- STL ---------------------------------------------------------------------------------
def stl_triangle(*v):
    return struct.pack("<12f", 0, 0, 1, *v) + b"\0\0"


STL_TRI = stl_triangle(0, 0, 0, 1, 0, 0, 0, 1, 0)
add("stl_empty.stl", b"", "empty")
add("stl_truncated_binary.stl", b"\0" * 80 + struct.pack("<I", 2) + STL_TRI + STL_TRI[:20], "truncated")
add("stl_count_lies.stl", b"\0" * 80 + struct.pack("<I", 0xFFFFFFFF) + STL_TRI, "truncated")
add("stl_zero_triangles.stl", b"\0" * 80 + struct.pack("<I", 0), "no triangles")
add("stl_nan_vertex.stl", b"\0" * 80 + struct.pack("<I", 1) + stl_triangle(0, 0, 0, float("nan"), 0, 0, 0, 1, 0),
    "non-finite")
add("stl_ascii_bad_number.stl", "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 x 0\n"
    "vertex 0 1 0\nendloop\nendfacet\nendsolid t\n", "ASCII STL")
add("stl_ascii_truncated.stl", "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n", "truncated")

# ---- OBJ ---------------------------------------------------------------------------------
OBJ_TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
add("obj_empty.obj", b"", "no triangles")
add("obj_index_zero.obj", OBJ_TRI + "f 0 1 2\n", "line 4")
add("obj_index_out_of_range.obj", OBJ_TRI + "f 1 2 4\n", "line 4")
add("obj_negative_index_out_of_range.obj", OBJ_TRI + "f -1 -2 -4\n", "line 4")
add("obj_bad_number.obj", "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n", "line 2")
add("obj_bad_face_token.obj", OBJ_TRI + "f 1 two 3\n", "line 4")
add("obj_inf_vertex.obj", "v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite")
add("obj_texcoord_index_zero.obj", OBJ_TRI + "vt 0 0\nf 1/0 2/0 3/0 4/0\n", "line 5")
add("obj_binary_garbage.obj", bytes(range(256)) * 4, "no triangles")


def main():
    for name in os.listdir(HERE):
        if name not in ("make_corpus.py", "README.md") and not name.startswith("fuzz-found-"):
            os.remove(os.path.join(HERE, name))
    lines = []
    for name, (data, phrase) in sorted(FILES.items()):
        with open(os.path.join(HERE, name), "wb") as f:
            f.write(data)
        lines.append(f"{name}\t{phrase}\n")
    with open(os.path.join(HERE, "expected.txt"), "w") as f:
        f.write("# NAME<TAB>a phrase its error message must contain (written by make_corpus.py)\n")
        f.writelines(lines)
    print(f"wrote {len(FILES)} files and expected.txt to {HERE}")


if __name__ == "__main__":
    main()
