#!/usr/bin/env python3
"""Regenerates the malformed point-cloud corpus in this folder.

Every file written here must make gascn's readers return an error (never panic, never allocate
what a header claims); `crates/gascn-core/tests/malformed.rs` reads them all, and checks the
error kind of some by name. The extension picks the reader.

    python3 tests/data/malformed/make_corpus.py      # needs numpy (the project venv has it)

Files named `fuzz-found-*` are inputs the mutation fuzzer saved; this script leaves them alone.
"""

import io
import os
import struct

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
FILES = {}


def add(name, data):
    assert name not in FILES, name
    FILES[name] = data if isinstance(data, bytes) else data.encode()


def ply_header(fmt, count, props="property float x\nproperty float y\nproperty float z\n", extra=""):
    return f"ply\nformat {fmt} 1.0\n{extra}element vertex {count}\n{props}end_header\n"


def floats(*v):
    return struct.pack(f"<{len(v)}f", *v)


# ---- PLY ---------------------------------------------------------------------------------
add("ply_empty.ply", b"")
add("ply_bad_magic.ply", "plx\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n")
add("ply_no_end_header.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n")
add("ply_no_format.ply", "ply\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
    "end_header\n1 2 3\n")
add("ply_truncated_binary.ply", ply_header("binary_little_endian", 100).encode() + floats(*range(30)))
add("ply_huge_count_binary.ply", ply_header("binary_little_endian", 4_000_000_000).encode() + floats(1, 2, 3))
add("ply_huge_count_ascii.ply", ply_header("ascii", 10**12) + "1 2 3\n4 5 6\n")
add("ply_count_overflows_u64.ply", ply_header("ascii", "99999999999999999999999") + "1 2 3\n")
add("ply_propertyless_element.ply",
    ply_header("ascii", 1, extra="element junk 1000000000000\n") + "1 2 3\n")
add("ply_missing_z.ply", ply_header("ascii", 2, props="property float x\nproperty float y\n") + "1 2\n3 4\n")
add("ply_no_vertex_element.ply",
    "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n")
add("ply_list_coordinate.ply",
    ply_header("ascii", 1, props="property list uchar float x\nproperty float y\nproperty float z\n")
    + "1 0.5 2 3\n")
add("ply_unknown_type.ply",
    ply_header("ascii", 1, props="property float16 x\nproperty float y\nproperty float z\n") + "1 2 3\n")
add("ply_inf_ascii.ply", ply_header("ascii", 2) + "0 0 0\n1 1e39 1\n")
add("ply_nan_binary.ply", ply_header("binary_little_endian", 2).encode()
    + floats(0, 0, 0) + struct.pack("<f", float("nan")) + floats(1, 1))
add("ply_zero_points.ply", ply_header("binary_little_endian", 0))
add("ply_ascii_short_line.ply", ply_header("ascii", 2) + "1 2 3\n4 5\n")
add("ply_non_utf8_header.ply", b"ply\nformat ascii 1.0\nelement vert\xffex 1\n"
    b"property float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n")
# Faces before the vertices whose list counts run past the end of the file.
add("ply_face_list_overrun.ply",
    b"ply\nformat binary_little_endian 1.0\nelement face 2\nproperty list uchar int vertex_indices\n"
    + ply_header("binary_little_endian", 1)[len("ply\nformat binary_little_endian 1.0\n"):].encode()
    + bytes([255]) + struct.pack("<3i", 0, 1, 2))

# ---- PCD ---------------------------------------------------------------------------------
def pcd_header(points, data="binary", fields="x y z", size="4 4 4", type_="F F F", count="1 1 1", width=None):
    width = points if width is None else width
    return (f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\n"
            f"TYPE {type_}\nCOUNT {count}\nWIDTH {width}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
            f"POINTS {points}\nDATA {data}\n")


add("pcd_empty.pcd", b"")
add("pcd_bad_magic.pcd", "hello world\nthis is not a point cloud\n")
add("pcd_no_data_line.pcd", pcd_header(1).replace("DATA binary\n", ""))
add("pcd_truncated_binary.pcd", pcd_header(10).encode() + floats(*range(12)))
add("pcd_huge_points.pcd", pcd_header(4_000_000_000).encode() + floats(1, 2, 3))
add("pcd_missing_z.pcd", pcd_header(1, "ascii", fields="x y", size="4 4", type_="F F", count="1 1") + "1 2\n")
add("pcd_nan_ascii.pcd", pcd_header(2, "ascii") + "1 2 3\n4 nan 6\n")
add("pcd_zero_points.pcd", pcd_header(0))
add("pcd_unsupported_type.pcd", pcd_header(1, "ascii", type_="F F X") + "1 2 3\n")
add("pcd_unsupported_size.pcd", pcd_header(1, "ascii", size="4 4 2") + "1 2 3\n")
add("pcd_unknown_data.pcd", pcd_header(1, "binary_lz4").encode() + floats(1, 2, 3))
add("pcd_width_points_mismatch.pcd", pcd_header(2, width=3).encode() + floats(*range(6)))
add("pcd_field_count_mismatch.pcd", pcd_header(1, size="4 4").encode() + floats(1, 2, 3))
add("pcd_ascii_short_line.pcd", pcd_header(2, "ascii") + "1 2 3\n4 5\n")
add("pcd_ascii_too_few_lines.pcd", pcd_header(3, "ascii") + "1 2 3\n4 5 6\n")
# binary_compressed whose size words lie: the uncompressed size does not match POINTS x 12,
# or the compressed size runs past the end of the file.
add("pcd_lzf_uncompressed_size_lies.pcd",
    pcd_header(1, "binary_compressed").encode() + struct.pack("<II", 13, 0xFFFFFFF0) + bytes([11]) + floats(1, 2, 3))
add("pcd_lzf_compressed_size_lies.pcd",
    pcd_header(1, "binary_compressed").encode() + struct.pack("<II", 0xFFFFFFF0, 12) + bytes([11]) + floats(1, 2, 3))
# A back-reference before the start of the output.
add("pcd_lzf_bad_backref.pcd",
    pcd_header(1, "binary_compressed").encode() + struct.pack("<II", 4, 12) + bytes([0x00, 0x41, 0x20, 0x05]))

# ---- NPY ---------------------------------------------------------------------------------
def npy(array, **kw):
    buf = io.BytesIO()
    np.save(buf, array, **kw)
    return buf.getvalue()


def npy_raw(header_dict, payload=b"", header_len=None):
    text = header_dict.encode()
    text += b" " * ((64 - (10 + len(text) + 1) % 64) % 64) + b"\n"
    n = len(text) if header_len is None else header_len
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", n) + text + payload


add("npy_empty.npy", b"")
add("npy_bad_magic.npy", b"\x93NUMPZ\x01\x00" + b"\x00" * 64)
add("npy_shape_n2.npy", npy(np.zeros((4, 2), np.float32)))
add("npy_dtype_int8.npy", npy(np.zeros((4, 3), np.int8)))
add("npy_dtype_structured.npy", npy(np.zeros(4, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])))
add("npy_one_dimensional.npy", npy(np.zeros(12, np.float32)))
add("npy_truncated.npy", npy(np.ones((100, 3), np.float32))[:-40])
add("npy_shape_lies.npy", npy_raw("{'descr': '<f4', 'fortran_order': False, 'shape': (1000000000000, 3), }",
                                 floats(1, 2, 3)))
add("npy_shape_overflow.npy", npy_raw("{'descr': '<f4', 'fortran_order': False, "
                                      "'shape': (4294967296, 4294967296, 3), }"))
add("npy_header_len_lies.npy", b"\x93NUMPY\x02\x00" + struct.pack("<I", 0xFFFFFFF0) + b"{'descr': '<f4'")
add("npy_nested_header.npy", npy_raw("{'descr': " + "(" * 5000 + "'<f4'" + ")" * 5000 + "}"))
add("npy_nan.npy", npy(np.array([[0, 0, 0], [1, np.nan, 1]], np.float32)))
add("npy_inf_from_f8.npy", npy(np.array([[0, 0, 0], [1e300, 1, 1]], np.float64)))
add("npy_zero_rows.npy", npy(np.zeros((0, 3), np.float32)))

# ---- XYZ ---------------------------------------------------------------------------------
add("xyz_empty.xyz", b"")
add("xyz_comments_only.xyz", "# just a comment\n\n   \n# another\n")
add("xyz_wrong_column_count.xyz", "1 2 3\n4 5 6\n7 8 9 10\n")
add("xyz_two_columns.xyz", "1 2\n3 4\n")
add("xyz_non_number.xyz", "1 2 3\n4 five 6\n")
add("xyz_non_utf8.xyz", b"1 2 3\n4 5 \xff\xfe\n")
add("xyz_nan.xyz", "1 2 3\nnan 5 6\n")
add("xyz_empty_column.xyz", "1,,3\n")
add("xyz_binary_garbage.txt", bytes(range(256)) * 4)


def main():
    for name in os.listdir(HERE):
        if name != os.path.basename(__file__) and not name.startswith("fuzz-found-") and name != "README.md":
            os.remove(os.path.join(HERE, name))
    for name, data in sorted(FILES.items()):
        with open(os.path.join(HERE, name), "wb") as f:
            f.write(data)
    print(f"wrote {len(FILES)} files to {HERE}")


if __name__ == "__main__":
    main()
