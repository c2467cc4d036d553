use super::*;

fn unit_square() -> TriMesh {
    TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
    .unwrap()
}

#[test]
fn area_normal_and_bounds() {
    let m = unit_square();
    assert!((m.area() - 1.0).abs() < 1e-12);
    assert_eq!(m.face_normal(0), [0.0, 0.0, 1.0]);
    assert_eq!(m.bounds(), Some(([0.0; 3], [1.0, 1.0, 0.0])));
}

#[test]
fn rejects_bad_indices_and_non_finite_vertices() {
    assert!(matches!(
        TriMesh::new(vec![[0.0; 3]; 2], vec![[0, 1, 2]]),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        TriMesh::new(vec![[f32::NAN, 0.0, 0.0]], vec![]),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn drops_degenerate_and_appends() {
    let mut m = unit_square();
    m.vertices.push([2.0, 0.0, 0.0]);
    m.triangles.push([0, 1, 4]); // collinear
    m.triangles.push([1, 1, 2]); // repeated index
    assert_eq!(m.drop_degenerate(), 2);
    assert_eq!(m.len(), 2);
    let other = unit_square();
    m.append(&other);
    assert_eq!(m.len(), 4);
    assert_eq!(m.triangles[2], [5, 6, 7]);
    assert!((m.area() - 2.0).abs() < 1e-12);
    m.flip();
    assert_eq!(m.face_normal(0), [0.0, 0.0, -1.0]);
}

// ---- formats and readers --------------------------------------------------------------------

use std::path::Path;

fn read(bytes: &[u8], format: MeshFormat) -> Result<TriMesh> {
    let name = format!("test.{}", format.name());
    read_mesh_bytes(bytes, format, Path::new(&name))
}

fn read_ok(bytes: &[u8], format: MeshFormat) -> TriMesh {
    match read(bytes, format) {
        Ok(m) => m,
        Err(e) => panic!("{format}: {e}"),
    }
}

fn read_err(bytes: &[u8], format: MeshFormat) -> String {
    match read(bytes, format) {
        Ok(m) => panic!("{format}: expected an error, read {} triangles", m.len()),
        Err(e) => e.to_string(),
    }
}

/// A unit cube `[0, 1]³` as 8 vertices and 6 outward quads (counter-clockwise from outside).
const CUBE_VERTICES: [[f32; 3]; 8] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 0.0, 1.0],
    [1.0, 1.0, 1.0],
    [0.0, 1.0, 1.0],
];
const CUBE_QUADS: [[u32; 4]; 6] = [
    [0, 3, 2, 1], // z = 0
    [4, 5, 6, 7], // z = 1
    [0, 1, 5, 4], // y = 0
    [2, 3, 7, 6], // y = 1
    [0, 4, 7, 3], // x = 0
    [1, 2, 6, 5], // x = 1
];

fn cube() -> TriMesh {
    let mut triangles = Vec::new();
    for q in CUBE_QUADS {
        fan_triangulate(&q, &mut triangles);
    }
    TriMesh::new(CUBE_VERTICES.to_vec(), triangles).unwrap()
}

fn cube_obj() -> String {
    let mut s = String::from("# cube\no cube\n");
    for v in CUBE_VERTICES {
        s += &format!("v {} {} {}\n", v[0], v[1], v[2]);
    }
    s += "vn 0 0 1\nvt 0.5 0.5\n";
    for q in CUBE_QUADS {
        s += &format!(
            "f {}/1/1 {}/1/1 {}/1/1 {}/1/1\n",
            q[0] + 1,
            q[1] + 1,
            q[2] + 1,
            q[3] + 1
        );
    }
    s
}

fn cube_off() -> String {
    let mut s = String::from("OFF\n# a cube\n8 6 12\n\n");
    for v in CUBE_VERTICES {
        s += &format!("{} {} {}\n", v[0], v[1], v[2]);
    }
    for q in CUBE_QUADS {
        s += &format!("4 {} {} {} {}  255 0 0\n", q[0], q[1], q[2], q[3]);
    }
    s
}

fn cube_ply_ascii() -> String {
    let mut s = String::from(
        "ply\nformat ascii 1.0\ncomment a cube\nelement vertex 8\nproperty float x\n\
         property float y\nproperty float z\nelement face 6\nproperty list uchar int vertex_indices\n\
         end_header\n",
    );
    for v in CUBE_VERTICES {
        s += &format!("{} {} {}\n", v[0], v[1], v[2]);
    }
    for q in CUBE_QUADS {
        s += &format!("4 {} {} {} {}\n", q[0], q[1], q[2], q[3]);
    }
    s
}

fn cube_stl_ascii() -> String {
    let m = cube();
    let mut s = String::from("solid cube\n");
    for i in 0..m.len() {
        let n = m.face_normal(i);
        s += &format!(
            "  facet normal {} {} {}\n    outer loop\n",
            n[0], n[1], n[2]
        );
        for c in m.corners(i) {
            s += &format!("      vertex {} {} {}\n", c[0], c[1], c[2]);
        }
        s += "    endloop\n  endfacet\n";
    }
    s + "endsolid cube\n"
}

/// A binary PLY cube with extra vertex properties (normals, colours), an element before the
/// vertices and one after the faces, `ushort`/`uint` list types, in either byte order.
fn cube_ply_binary(big_endian: bool) -> Vec<u8> {
    let order = if big_endian { "big" } else { "little" };
    let mut b = format!(
        "ply\nformat binary_{order}_endian 1.0\nelement material 2\nproperty list uchar uchar name\n\
         property float shininess\nelement vertex 8\nproperty double x\nproperty float nx\n\
         property float y\nproperty float z\nproperty uchar red\nproperty list uchar float uv\n\
         element face 6\nproperty uchar flags\nproperty list ushort uint vertex_index\n\
         element edge 1\nproperty int a\nproperty int b\nend_header\n"
    )
    .into_bytes();
    let f32b = |x: f32| {
        if big_endian {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    for _ in 0..2 {
        b.extend([3, b'a', b'b', b'c']);
        b.extend(f32b(0.5));
    }
    for v in CUBE_VERTICES {
        let x = f64::from(v[0]);
        b.extend(if big_endian {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        });
        b.extend(f32b(9.0));
        b.extend(f32b(v[1]));
        b.extend(f32b(v[2]));
        b.push(200);
        b.push(2);
        b.extend(f32b(0.1));
        b.extend(f32b(0.2));
    }
    for q in CUBE_QUADS {
        b.push(7);
        b.extend(if big_endian {
            4u16.to_be_bytes()
        } else {
            4u16.to_le_bytes()
        });
        for i in q {
            b.extend(if big_endian {
                i.to_be_bytes()
            } else {
                i.to_le_bytes()
            });
        }
    }
    b.extend([0u8; 8]);
    b
}

fn assert_is_cube(m: &TriMesh, what: &str) {
    assert_eq!(m.len(), 12, "{what}: triangle count");
    assert!((m.area() - 6.0).abs() < 1e-9, "{what}: area {}", m.area());
    assert_eq!(m.bounds(), Some(([0.0; 3], [1.0; 3])), "{what}: bounds");
}

#[test]
fn a_cube_in_every_format_has_area_six() {
    assert_is_cube(&read_ok(cube_obj().as_bytes(), MeshFormat::Obj), "OBJ");
    assert_is_cube(&read_ok(cube_off().as_bytes(), MeshFormat::Off), "OFF");
    assert_is_cube(
        &read_ok(cube_ply_ascii().as_bytes(), MeshFormat::Ply),
        "PLY ascii",
    );
    assert_is_cube(&read_ok(&cube_ply_binary(false), MeshFormat::Ply), "PLY le");
    assert_is_cube(&read_ok(&cube_ply_binary(true), MeshFormat::Ply), "PLY be");
    assert_is_cube(
        &read_ok(cube_stl_ascii().as_bytes(), MeshFormat::Stl),
        "STL ascii",
    );
}

#[test]
fn readers_keep_vertex_order_and_quad_winding() {
    for (m, what) in [
        (read_ok(cube_off().as_bytes(), MeshFormat::Off), "OFF"),
        (read_ok(cube_ply_ascii().as_bytes(), MeshFormat::Ply), "PLY"),
        (read_ok(&cube_ply_binary(true), MeshFormat::Ply), "PLY be"),
    ] {
        assert_eq!(m, cube(), "{what}");
    }
    // Outward normals: the z = 0 face points down.
    let m = read_ok(cube_obj().as_bytes(), MeshFormat::Obj);
    let down = (0..m.len())
        .filter(|&i| m.face_normal(i) == [0.0, 0.0, -1.0])
        .count();
    assert_eq!(down, 2);
}

#[test]
fn polygons_are_fan_triangulated() {
    let obj = "v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\nf 1 2 3 4 5\nf 1 2 3 4\nf 1 2 3\n";
    assert_eq!(read_ok(obj.as_bytes(), MeshFormat::Obj).len(), 3 + 2 + 1);
    let off = "OFF 5 3 0\n0 0 0\n1 0 0\n2 1 0\n1 2 0\n0 1 0\n5 0 1 2 3 4\n4 0 1 2 3\n3 0 1 2\n";
    let m = read_ok(off.as_bytes(), MeshFormat::Off);
    assert_eq!(m.len(), 6);
    assert_eq!(&m.triangles[..3], &[[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    let ply = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n\
               property float z\nelement face 2\nproperty list uchar int vertex_indices\n\
               end_header\n0 0 0\n1 0 0\n2 1 0\n1 2 0\n0 1 0\n5 0 1 2 3 4\n4 0 1 2 3\n";
    assert_eq!(read_ok(ply.as_bytes(), MeshFormat::Ply).len(), 5);
    // The pentagon's area: the fan covers it exactly.
    let m = read_ok(
        b"OFF\n5 1 0\n0 0 0\n1 0 0\n2 1 0\n1 2 0\n0 1 0\n5 0 1 2 3 4\n",
        MeshFormat::Off,
    );
    assert!((m.area() - 2.5).abs() < 1e-9, "{}", m.area());
}

#[test]
fn obj_negative_indices_groups_and_objects_merge() {
    let obj = "mtllib missing.mtl\no first\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf -3 -2 -1\n\
               g second\nv 0 0 1\nv 1 0 1\nv 0 1 1 1\nf -3 -2 -1\ns 1\no third\nf 1//1 5//1 6//1\n\
               l 1 2\np 1\n";
    let m = read_ok(obj.as_bytes(), MeshFormat::Obj);
    assert_eq!(m.len(), 3);
    let mut corners: Vec<[Point3; 3]> = (0..m.len()).map(|i| m.corners(i)).collect();
    corners.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(
        corners[0],
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    );
    assert_eq!(
        corners[1],
        [[0.0, 0.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]
    );
    assert_eq!(
        corners[2],
        [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]
    );
    // `w` divides, vertex colours are ignored even when only some vertices have them.
    let obj = "v 0 0 0 2\nv 2 0 0 2\nv 0 2 0 1 0.5 0.5\nf 1 2 3\n";
    let m = read_ok(obj.as_bytes(), MeshFormat::Obj);
    assert!((m.area() - 1.0).abs() < 1e-9, "{}", m.area());
}

#[test]
fn ply_faces_before_vertices_and_vertex_index_name() {
    let ply = "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar uint vertex_index\n\
               element vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
               property uchar red\nend_header\n3 0 1 2\n0 0 0 1\n1 0 0 2\n0 1 0 3\n";
    let m = read_ok(ply.as_bytes(), MeshFormat::Ply);
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert!((m.area() - 0.5).abs() < 1e-9);
}

#[test]
fn off_variants_and_comments() {
    let coff = "COFF # coloured\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255 # x\n\
                0 1 0 0 0 255 255\n3 0 1 2 0.5 0.5 0.5 1\n";
    assert_eq!(read_ok(coff.as_bytes(), MeshFormat::Off).len(), 1);
    let noff = "NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n";
    assert_eq!(read_ok(noff.as_bytes(), MeshFormat::Off).len(), 1);
    let bare = "3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    assert_eq!(read_ok(bare.as_bytes(), MeshFormat::Off).len(), 1);
    assert!(matches!(
        read(b"4OFF\n1 0 0\n0 0 0 0\n", MeshFormat::Off),
        Err(Error::Unsupported { .. })
    ));
}

#[test]
fn stl_ascii_binary_and_binary_with_solid_header() {
    let ascii = read_ok(cube_stl_ascii().as_bytes(), MeshFormat::Stl);
    assert_eq!(ascii.vertices.len(), 8, "identical corners are merged");
    let mut binary = Vec::new();
    stl::write(&mut binary, &cube(), Path::new("cube.stl")).unwrap();
    assert_is_cube(&read_ok(&binary, MeshFormat::Stl), "STL binary");
    // A binary STL whose free-text header starts with `solid`, as some exporters write.
    binary[..11].copy_from_slice(b"solid cube ");
    assert_is_cube(
        &read_ok(&binary, MeshFormat::Stl),
        "STL binary, `solid` header",
    );
}

#[test]
fn degenerate_faces_are_dropped_and_an_all_degenerate_mesh_is_an_error() {
    let off = "OFF\n4 3 0\n0 0 0\n1 0 0\n0 1 0\n2 0 0\n3 0 1 2\n3 0 1 3\n3 0 0 2\n";
    assert_eq!(read_ok(off.as_bytes(), MeshFormat::Off).len(), 1);
    let msg = read_err(
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n",
        MeshFormat::Off,
    );
    assert!(
        msg.contains("no triangles") && msg.contains("degenerate"),
        "{msg}"
    );
    let msg = read_err(b"OFF\n3 0 0\n0 0 0\n1 0 0\n2 0 0\n", MeshFormat::Off);
    assert!(
        msg.contains("no triangles") && msg.contains("test.off"),
        "{msg}"
    );
}

#[test]
fn errors_name_the_file_the_line_and_the_problem() {
    let msg = read_err(
        b"OFF\n3 1 0\n0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n",
        MeshFormat::Off,
    );
    assert!(msg.contains("line 4") && msg.contains("`zero`"), "{msg}");
    let msg = read_err(
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
        MeshFormat::Off,
    );
    assert!(msg.contains("line 6") && msg.contains("`3`"), "{msg}");
    let msg = read_err(
        b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n",
        MeshFormat::Off,
    );
    assert!(
        msg.contains("line 4") && msg.contains("non-finite"),
        "{msg}"
    );
    let msg = read_err(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", MeshFormat::Obj);
    assert!(msg.contains("line 4") && msg.contains("test.obj"), "{msg}");
    let msg = read_err(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 0\n", MeshFormat::Obj);
    assert!(msg.contains("line 5"), "{msg}");
    let msg = read_err(b"v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n", MeshFormat::Obj);
    assert!(msg.contains("line 2"), "{msg}");
    let msg = read_err(b"v 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n", MeshFormat::Obj);
    assert!(
        msg.contains("line 2") && msg.contains("non-finite"),
        "{msg}"
    );
    let ply = cube_ply_ascii().replace("4 1 2 6 5", "4 1 2 6 8");
    let msg = read_err(ply.as_bytes(), MeshFormat::Ply);
    assert!(
        msg.contains("face 5") && msg.contains("out of range"),
        "{msg}"
    );
    let ply = cube_ply_ascii().replace("4 1 2 6 5", "4 1 2 6");
    let msg = read_err(ply.as_bytes(), MeshFormat::Ply);
    assert!(msg.contains("line 24"), "{msg}");
    let mut bin = cube_ply_binary(false);
    bin.truncate(bin.len() - 20);
    let msg = read_err(&bin, MeshFormat::Ply);
    assert!(msg.contains("truncated"), "{msg}");
}

#[test]
fn format_from_path() {
    assert_eq!(
        MeshFormat::from_path(Path::new("a/b.OBJ")).unwrap(),
        MeshFormat::Obj
    );
    assert_eq!(
        MeshFormat::from_path(Path::new("b.Off")).unwrap(),
        MeshFormat::Off
    );
    assert_eq!(
        MeshFormat::from_path(Path::new("b.stl")).unwrap(),
        MeshFormat::Stl
    );
    for bad in ["mesh.pcd", "mesh"] {
        let e = MeshFormat::from_path(Path::new(bad)).unwrap_err();
        assert!(matches!(e, Error::Unsupported { .. }));
        assert!(e.to_string().contains(bad), "{e}");
    }
}

#[test]
fn every_format_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    // Values that need all of f32's digits.
    let mut m = cube();
    m.map_vertices(|v| v.map(|c| c * 0.123_456_79 + 1e-7));
    for format in [
        MeshFormat::Obj,
        MeshFormat::Ply,
        MeshFormat::Off,
        MeshFormat::Stl,
    ] {
        let path = dir.path().join(format!("cube.{}", format.name()));
        write_mesh(&path, &m).unwrap();
        let back = read_mesh(&path).unwrap();
        if matches!(format, MeshFormat::Stl | MeshFormat::Obj) {
            // STL stores corners, not indices; `tobj` numbers OBJ vertices in order of use:
            // compare the triangles' corners.
            let corners = |m: &TriMesh| (0..m.len()).map(|i| m.corners(i)).collect::<Vec<_>>();
            assert_eq!(corners(&back), corners(&m), "{format}");
        } else {
            assert_eq!(back, m, "{format}");
        }
    }
    // Nothing is written for an empty or invalid mesh.
    let path = dir.path().join("empty.ply");
    assert!(write_mesh(&path, &TriMesh::default()).is_err());
    let broken = TriMesh {
        vertices: vec![[0.0; 3]],
        triangles: vec![[0, 1, 2]],
    };
    assert!(write_mesh(&path, &broken).is_err());
    assert!(!path.exists());
}

fn ycb_can() -> TriMesh {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/ycb_002_master_chef_can.ply");
    read_mesh(path).unwrap()
}

#[test]
fn the_ycb_can_loads_and_samples_on_its_surface() {
    let can = ycb_can();
    assert_eq!(can.vertices.len(), 8006);
    assert!(
        can.len() <= 16384 && can.len() > 16000,
        "{} triangles",
        can.len()
    );
    let area = can.area();
    // A can of about 10 cm diameter and 14 cm height: roughly 0.06 m² of surface.
    assert!(area > 0.03 && area < 0.1, "area {area} m²");
    let cloud = sample_surface(&can, DEFAULT_SAMPLES, 1).unwrap();
    assert_eq!(cloud.len(), DEFAULT_SAMPLES);
    let (lo, hi) = can.bounds().unwrap();
    for p in &cloud.points {
        assert!(
            (0..3).all(|d| p[d] >= lo[d] - 1e-6 && p[d] <= hi[d] + 1e-6),
            "{p:?}"
        );
    }
    // A subset checked exactly: each lies on one of the can's triangles.
    for p in cloud.points.iter().step_by(97) {
        let d = (0..can.len())
            .map(|i| distance_to_triangle(*p, can.corners(i)))
            .fold(f64::INFINITY, f64::min);
        assert!(d < 1e-6, "{p:?} is {d} m off the surface");
    }
}

/// Optional: every YCB development mesh loads (skipped where the shared folder is absent).
#[test]
fn the_ycb_dev_set_loads_when_present() {
    let Ok(dir) = std::fs::read_dir("/work/shared/data/ycb-dev") else {
        eprintln!("skipped: /work/shared/data/ycb-dev is absent");
        return;
    };
    for entry in dir.flatten() {
        let path = entry.path();
        if path.extension().is_some_and(|e| e == "ply") {
            let m = read_mesh(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(m.area() > 0.0, "{}", path.display());
        }
    }
}

// ---- sampling -------------------------------------------------------------------------------

fn sub(a: Point3, b: Point3) -> [f64; 3] {
    [0, 1, 2].map(|d| f64::from(a[d]) - f64::from(b[d]))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Exact distance from `p` to the triangle `[a, b, c]` (closest point by Voronoi regions).
fn distance_to_triangle(p: Point3, [a, b, c]: [Point3; 3]) -> f64 {
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let at = |s: f64, t: f64| {
        let q = [0, 1, 2].map(|d| f64::from(a[d]) + s * ab[d] + t * ac[d]);
        let r = [0, 1, 2].map(|d| f64::from(p[d]) - q[d]);
        dot(r, r).sqrt()
    };
    // Solve the unconstrained minimum in the plane, then clamp to the edges if outside.
    let (d00, d01, d11) = (dot(ab, ab), dot(ab, ac), dot(ac, ac));
    let (d20, d21) = (dot(ap, ab), dot(ap, ac));
    let den = d00 * d11 - d01 * d01;
    if den <= 0.0 {
        return f64::INFINITY;
    }
    let s = (d11 * d20 - d01 * d21) / den;
    let t = (d00 * d21 - d01 * d20) / den;
    if s >= 0.0 && t >= 0.0 && s + t <= 1.0 {
        return at(s, t);
    }
    // Outside: the closest point is on an edge; minimise over the three edges.
    let on_edge = |s0: f64, t0: f64, ds: f64, dt: f64| {
        let dir = [0, 1, 2].map(|d| ds * ab[d] + dt * ac[d]);
        let start = [0, 1, 2].map(|d| s0 * ab[d] + t0 * ac[d]);
        let rel = [0, 1, 2].map(|d| ap[d] - start[d]);
        let u = (dot(rel, dir) / dot(dir, dir)).clamp(0.0, 1.0);
        at(s0 + u * ds, t0 + u * dt)
    };
    on_edge(0.0, 0.0, 1.0, 0.0)
        .min(on_edge(0.0, 0.0, 0.0, 1.0))
        .min(on_edge(1.0, 0.0, -1.0, 1.0))
}

/// The unit square split into one triangle of area 1/2 and `n` slivers filling the other half.
fn square_with_slivers(n: u32) -> TriMesh {
    let mut vertices = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]];
    let mut triangles = vec![[0, 1, 2]];
    // The top edge from (1, 1) to (0, 1) in n steps, fanned from the origin.
    for k in 1..=n {
        vertices.push([1.0 - k as f32 / n as f32, 1.0, 0.0]);
        triangles.push([0, 2 + k - 1, 2 + k]);
    }
    TriMesh::new(vertices, triangles).unwrap()
}

/// A cube `[0, 1]³` whose `x = 1` face is a 20 × 20 grid of small triangles.
fn cube_with_fine_face() -> TriMesh {
    let mut m = cube();
    // Drop the coarse x = 1 face (the last quad) and add the grid.
    m.triangles.truncate(10);
    let g = 20u32;
    let base = m.vertices.len() as u32;
    for j in 0..=g {
        for i in 0..=g {
            m.vertices
                .push([1.0, i as f32 / g as f32, j as f32 / g as f32]);
        }
    }
    let at = |i: u32, j: u32| base + j * (g + 1) + i;
    for j in 0..g {
        for i in 0..g {
            m.triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            m.triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    m
}

/// An icosphere-like sphere: an octahedron subdivided `levels` times, projected to the sphere
/// of radius 1 around `centre`.
fn sphere(centre: Point3, levels: u32) -> TriMesh {
    let mut tris: Vec<[[f64; 3]; 3]> = Vec::new();
    let axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                let a = axes[0].map(|c: f64| c * sx);
                let b = axes[1].map(|c: f64| c * sy);
                let c = axes[2].map(|c: f64| c * sz);
                tris.push([a, b, c]);
            }
        }
    }
    let norm = |v: [f64; 3]| {
        let l = dot(v, v).sqrt();
        v.map(|c| c / l)
    };
    let mid = |a: [f64; 3], b: [f64; 3]| norm([0, 1, 2].map(|d| (a[d] + b[d]) / 2.0));
    for _ in 0..levels {
        tris = tris
            .iter()
            .flat_map(|&[a, b, c]| {
                let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
                [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
            })
            .collect();
    }
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for t in tris {
        let base = vertices.len() as u32;
        for v in t {
            vertices.push([0, 1, 2].map(|d| (v[d] + f64::from(centre[d])) as f32));
        }
        triangles.push([base, base + 1, base + 2]);
    }
    TriMesh::new(vertices, triangles).unwrap()
}

/// Asserts that `count` of `n` samples is within 5 binomial standard deviations of `p · n`.
fn assert_fraction(count: usize, n: usize, p: f64, what: &str) {
    let expected = p * n as f64;
    let sigma = (n as f64 * p * (1.0 - p)).sqrt();
    let dev = (count as f64 - expected).abs();
    assert!(
        dev <= 5.0 * sigma,
        "{what}: {count} of {n} samples, expected {expected:.0} ± {:.0} (5σ)",
        5.0 * sigma
    );
}

#[test]
fn sampling_is_deterministic_for_a_seed_and_thread_count() {
    let m = sphere([0.0; 3], 3);
    let n = 10_000; // several chunks
    let a = sample_surface(&m, n, 5).unwrap();
    assert_eq!(a, sample_surface(&m, n, 5).unwrap());
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| sample_surface(&m, n, 5).unwrap());
    assert_eq!(a, one_thread);
    let b = sample_surface(&m, n, 6).unwrap();
    assert_ne!(a.points, b.points);
    // A prefix of a longer draw: the chunked streams do not depend on `n`.
    let longer = sample_surface(&m, n + 1000, 5).unwrap();
    assert_eq!(&longer.points[..n], &a.points[..]);
}

#[test]
fn samples_lie_on_the_square_and_cube_with_the_face_normal() {
    let square = square_with_slivers(50);
    let c = sample_surface(&square, 5000, 1).unwrap();
    let normals = c.normals.as_ref().unwrap();
    for (p, n) in c.points.iter().zip(normals) {
        assert_eq!(p[2], 0.0);
        assert!((0..2).all(|d| (0.0..=1.0).contains(&p[d])), "{p:?}");
        assert_eq!(*n, [0.0, 0.0, 1.0]);
    }
    let cube = cube_with_fine_face();
    let c = sample_surface(&cube, 5000, 2).unwrap();
    for (p, n) in c.points.iter().zip(c.normals.as_ref().unwrap()) {
        // Distance to the cube's surface: the smallest distance to one of the six planes, for
        // a point inside the closed cube.
        assert!((0..3).all(|d| (0.0..=1.0).contains(&p[d])), "{p:?}");
        let d = (0..3)
            .map(|k| p[k].min(1.0 - p[k]))
            .fold(f32::INFINITY, f32::min);
        assert!(d < 1e-6, "{p:?} is {d} inside the cube");
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-6, "normal {n:?}");
        // The outward normal of the face the point is on.
        let axis = (0..3).find(|&k| n[k].abs() > 0.5).unwrap();
        let expected = if n[axis] > 0.0 { 1.0 } else { 0.0 };
        assert!((p[axis] - expected).abs() < 1e-6, "{p:?} with normal {n:?}");
    }
}

#[test]
fn sampling_is_uniform_by_area() {
    let n = 40_000;
    // One big triangle (x > y) and 200 slivers: half the samples each, and every spatial
    // region gets its area's share.
    let c = sample_surface(&square_with_slivers(200), n, 11).unwrap();
    let count = |f: &dyn Fn(&Point3) -> bool| c.points.iter().filter(|p| f(p)).count();
    assert_fraction(count(&|p| p[0] > p[1]), n, 0.5, "big triangle");
    assert_fraction(count(&|p| p[0] < 0.25), n, 0.25, "x < 1/4");
    assert_fraction(count(&|p| p[1] > 0.9), n, 0.1, "y > 0.9");
    assert_fraction(
        count(&|p| (p[0] - 0.5).powi(2) + (p[1] - 0.5).powi(2) < 0.04),
        n,
        std::f64::consts::PI * 0.04,
        "disc of radius 0.2",
    );
    // The cube with one finely divided face: 1/6 per face whatever the triangle count.
    let c = sample_surface(&cube_with_fine_face(), n, 12).unwrap();
    let normals = c.normals.as_ref().unwrap();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let k = normals.iter().filter(|nr| nr[axis] == sign).count();
            assert_fraction(k, n, 1.0 / 6.0, &format!("face {sign} along axis {axis}"));
        }
    }
    let near_corner = c
        .points
        .iter()
        .filter(|p| p[0] > 0.5 && p[1] > 0.5 && p[2] > 0.5)
        .count();
    // Three half-faces of area 1/4 each touch that octant.
    assert_fraction(near_corner, n, 0.75 / 6.0, "octant at (1, 1, 1)");
}

#[test]
fn samples_on_a_sphere_average_to_its_centre() {
    let centre = [1.0, -2.0, 3.0];
    let m = sphere(centre, 4);
    let n = 30_000;
    let c = sample_surface(&m, n, 3).unwrap();
    for d in 0..3 {
        let mean = c.points.iter().map(|p| f64::from(p[d])).sum::<f64>() / n as f64;
        // Each coordinate has variance about 1/3 around the centre: 5σ of the mean.
        let tol = 5.0 * (1.0 / (3.0 * n as f64)).sqrt();
        assert!(
            (mean - f64::from(centre[d])).abs() < tol,
            "axis {d}: mean {mean}"
        );
    }
    for p in &c.points {
        let r = dot(sub(*p, centre), sub(*p, centre)).sqrt();
        assert!(r <= 1.0 + 1e-5 && r > 0.99, "radius {r}");
    }
}

#[test]
fn sampling_rejects_zero_samples_and_zero_area() {
    let m = unit_square();
    assert!(matches!(
        sample_surface(&m, 0, 0),
        Err(Error::InvalidArgument { name: "n", .. })
    ));
    assert!(sample_surface(&TriMesh::default(), 10, 0).is_err());
    let flat = TriMesh::new(
        vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let e = sample_surface(&flat, 10, 0).unwrap_err();
    assert!(e.to_string().contains("area 0"), "{e}");
    // Zero-area triangles among others are never chosen.
    let mut m = unit_square();
    m.triangles.push([0, 0, 1]);
    let c = sample_surface(&m, 2000, 0).unwrap();
    assert!(c.normals.unwrap().iter().all(|n| *n == [0.0, 0.0, 1.0]));
}

#[test]
fn obj_face_tokens_with_extra_parts_name_their_line() {
    let text = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1/2/3/4 2 3\n";
    let err = read_mesh_bytes(text, MeshFormat::Obj, Path::new("extra.obj")).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("extra.obj") && msg.contains("line 5"), "{msg}");
}
