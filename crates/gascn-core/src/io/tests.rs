use std::path::{Path, PathBuf};

use proptest::prelude::*;

use super::*;
use crate::cloud::{Point3, Point3d};

const ALL_FORMATS: [Format; 8] = [
    Format::Ply(PlyEncoding::Ascii),
    Format::Ply(PlyEncoding::BinaryLittleEndian),
    Format::Ply(PlyEncoding::BinaryBigEndian),
    Format::Pcd(PcdEncoding::Ascii),
    Format::Pcd(PcdEncoding::Binary),
    Format::Pcd(PcdEncoding::BinaryCompressed),
    Format::Npy,
    Format::Xyz,
];

fn ext(format: Format) -> &'static str {
    match format {
        Format::Ply(_) => "ply",
        Format::Pcd(_) => "pcd",
        Format::Npy => "npy",
        Format::Xyz => "xyz",
    }
}

/// What a format keeps of `cloud` when written.
fn kept(cloud: &PointCloud, format: Format) -> PointCloud {
    let mut c = cloud.clone();
    match format {
        Format::Npy => {
            c.normals = None;
            c.colors = None;
        }
        Format::Xyz => c.colors = None,
        _ => {}
    }
    c
}

fn sample_cloud(n: usize, normals: bool, colors: bool) -> PointCloud {
    let points: Vec<Point3> = (0..n)
        .map(|i| {
            let t = i as f32;
            [t * 0.125 - 3.0, (t * 0.37).sin() * 1e-3, 1e6 / (t + 1.0)]
        })
        .collect();
    let normals = normals.then(|| {
        (0..n)
            .map(|i| [0.0, (i as f32).cos(), -(i as f32).sin()])
            .collect()
    });
    let colors = colors.then(|| {
        (0..n)
            .map(|i| [i as u8, (i * 7) as u8, 255 - i as u8])
            .collect()
    });
    PointCloud::new(points, normals, colors).expect("consistent lengths")
}

fn bytes_of(path: &Path) -> Vec<u8> {
    std::fs::read(path).expect("written file")
}

fn read_as(bytes: &[u8], format: Format) -> Result<PointCloud> {
    read_point_cloud_bytes(bytes, format, Path::new("mem.file"))
}

fn repo_data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data")
        .join(name)
}

#[test]
fn format_names_round_trip() {
    for f in ALL_FORMATS {
        assert_eq!(Format::parse(f.name()).expect("canonical name"), f);
        assert_eq!(f.to_string(), f.name());
    }
    assert_eq!(
        Format::parse("ply").expect("alias"),
        Format::Ply(PlyEncoding::BinaryLittleEndian)
    );
    assert_eq!(
        Format::parse(" PCD ").expect("alias"),
        Format::Pcd(PcdEncoding::Binary)
    );
    let err = Format::parse("obj").expect_err("unknown");
    assert!(
        matches!(err, Error::InvalidArgument { name: "format", .. }),
        "{err}"
    );
    assert!(err.to_string().contains("pcd-compressed"));
}

#[test]
fn format_from_extension() {
    let f = |p: &str| Format::from_path(Path::new(p));
    assert_eq!(
        f("a/b.ply").expect("ply"),
        Format::Ply(PlyEncoding::BinaryLittleEndian)
    );
    assert_eq!(f("b.PCD").expect("pcd"), Format::Pcd(PcdEncoding::Binary));
    assert_eq!(f("b.npy").expect("npy"), Format::Npy);
    for p in ["b.xyz", "b.txt", "b.pts"] {
        assert_eq!(f(p).expect("xyz"), Format::Xyz);
    }
    let err = f("dir/mesh.obj").expect_err("unknown extension");
    assert!(matches!(err, Error::Unsupported { .. }));
    assert!(
        err.to_string().contains("mesh.obj") && err.to_string().contains(".obj"),
        "{err}"
    );
    assert!(matches!(
        f("noext").expect_err("none"),
        Error::Unsupported { .. }
    ));
}

#[test]
fn round_trips_every_format_and_attribute_combination() {
    let dir = tempfile::tempdir().expect("tempdir");
    for format in ALL_FORMATS {
        for (normals, colors) in [(false, false), (true, false), (false, true), (true, true)] {
            let cloud = sample_cloud(37, normals, colors);
            let path = dir.path().join(format!(
                "c-{}-{normals}-{colors}.{}",
                format.name(),
                ext(format)
            ));
            write_point_cloud_as(&path, &cloud, format).expect("write");
            let back = read_point_cloud(&path).expect("read back");
            assert_eq!(
                back,
                kept(&cloud, format),
                "{} normals={normals} colors={colors}",
                format.name()
            );
        }
    }
    // Nothing but the targets is left in the directory.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn extension_picks_the_default_encoding() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cloud = sample_cloud(5, false, false);
    let ply = dir.path().join("a.ply");
    write_point_cloud(&ply, &cloud).expect("write");
    assert!(bytes_of(&ply).starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    let pcd = dir.path().join("a.pcd");
    write_point_cloud(&pcd, &cloud).expect("write");
    let text = String::from_utf8_lossy(&bytes_of(&pcd)).into_owned();
    assert!(text.contains("\nDATA binary\n"), "{text}");
}

#[test]
fn reads_the_ycb_mesh_as_its_vertices() {
    let path = repo_data("ycb_002_master_chef_can.ply");
    let cloud = read_point_cloud(&path).expect("YCB mesh");
    assert_eq!(cloud.len(), 8006);
    assert!(cloud.normals.is_none() && cloud.colors.is_none());
    assert_eq!(cloud.points[0], [-0.061088, -0.035114, 0.002747]);
    let (lo, hi) = cloud.bounds().expect("non-empty");
    // A soup can of about 10 cm, in metres.
    assert!(
        (0..3).all(|d| hi[d] - lo[d] > 0.05 && hi[d] - lo[d] < 0.3),
        "{lo:?} {hi:?}"
    );
}

#[test]
fn binary_ply_reads_fast() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("big.ply");
    let cloud = sample_cloud(16_384, true, true);
    write_point_cloud(&path, &cloud).expect("write");
    let bytes = bytes_of(&path);
    let start = std::time::Instant::now();
    let back = read_as(&bytes, Format::Ply(PlyEncoding::BinaryLittleEndian)).expect("read");
    let elapsed = start.elapsed();
    assert_eq!(back, cloud);
    // Typically ~0.3 ms; the bound only catches a regression to per-vertex maps.
    assert!(elapsed.as_millis() < 50, "{elapsed:?}");
}

fn ply_ascii(header_props: &str, count: usize, rows: &str, tail: &str) -> Vec<u8> {
    format!(
        "ply\nformat ascii 1.0\ncomment test\nelement vertex {count}\n{header_props}{tail}end_header\n{rows}"
    )
    .into_bytes()
}

#[test]
fn ply_reads_other_types_colours_and_skips_the_rest() {
    // double coordinates, float colours in 0..1, an extra property, faces after the vertices.
    let bytes = ply_ascii(
        "property double x\nproperty double y\nproperty double z\nproperty float intensity\n\
         property float red\nproperty float green\nproperty float blue\n",
        2,
        "1.5 -2 3 0.7 0 0.5 1\n4 5 6 0.1 1 0.25 0\n3 0 1 1\n",
        "element face 1\nproperty list uchar int vertex_indices\n",
    );
    let c = read_as(&bytes, Format::Ply(PlyEncoding::Ascii)).expect("ascii ply");
    assert_eq!(c.points, vec![[1.5, -2.0, 3.0], [4.0, 5.0, 6.0]]);
    assert_eq!(c.colors, Some(vec![[0, 128, 255], [255, 64, 0]]));
    assert_eq!(c.normals, None);

    // Integer coordinates and uchar colours, normals, binary big-endian, with an element
    // before the vertices that holds a list.
    let mut b =
        b"ply\nformat binary_big_endian 1.0\nelement camera 2\nproperty list uchar short k\n\
        element vertex 2\nproperty int x\nproperty short y\nproperty uchar z\nproperty float nx\n\
        property float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\n\
        property uchar blue\nproperty list uchar int extra\nend_header\n"
            .to_vec();
    b.extend([2, 0, 1, 0, 2, 0]); // camera 0: [1, 2]; camera 1: []
    for (x, y, z, n, extra) in [
        (-7i32, 300i16, 9u8, [0f32, 0.0, 1.0], 1u8),
        (1, -1, 255, [1.0, 0.0, 0.0], 0),
    ] {
        b.extend(x.to_be_bytes());
        b.extend(y.to_be_bytes());
        b.push(z);
        for v in n {
            b.extend(v.to_be_bytes());
        }
        b.extend([10, 20, 30, extra]);
        b.extend(std::iter::repeat_n(0xab, 4 * usize::from(extra)));
    }
    let c = read_as(&b, Format::Ply(PlyEncoding::BinaryLittleEndian)).expect("binary ply");
    assert_eq!(c.points, vec![[-7.0, 300.0, 9.0], [1.0, -1.0, 255.0]]);
    assert_eq!(c.normals, Some(vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]));
    assert_eq!(c.colors, Some(vec![[10, 20, 30]; 2]));
}

#[test]
fn header_comments_may_be_in_any_encoding() {
    let ply = b"ply\nformat ascii 1.0\ncomment cr\xe9\xe9\nobj_info \xff\nelement vertex 1\n\
        property float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
    let c = read_as(ply, Format::Ply(PlyEncoding::Ascii)).expect("Latin-1 comment");
    assert_eq!(c.points, vec![[1.0, 2.0, 3.0]]);
    let pcd =
        b"# .PCD v0.7 \xe9\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n";
    let c = read_as(pcd, Format::Pcd(PcdEncoding::Ascii)).expect("Latin-1 comment");
    assert_eq!(c.points, vec![[1.0, 2.0, 3.0]]);
}

#[test]
fn ply_missing_coordinate_names_it() {
    let bytes = ply_ascii(
        "property float x\nproperty float y\nproperty float nz\n",
        1,
        "1 2 3\n",
        "",
    );
    let err = read_as(&bytes, Format::Ply(PlyEncoding::Ascii)).expect_err("no z");
    assert!(matches!(err, Error::Format { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("`z`") && msg.contains("mem.file") && !msg.contains("`x`"),
        "{msg}"
    );
}

#[test]
fn ply_header_lies_are_caught_before_reading() {
    // A huge count on a tiny file, in each encoding, and a property-less element that ply-rs
    // would loop over.
    for enc in ["ascii", "binary_little_endian", "binary_big_endian"] {
        let bytes = format!(
            "ply\nformat {enc} 1.0\nelement vertex 4000000000000\nproperty float x\nproperty float y\n\
             property float z\nend_header\n1 2 3\n"
        );
        let err =
            read_as(bytes.as_bytes(), Format::Ply(PlyEncoding::Ascii)).expect_err("lying count");
        assert!(err.to_string().contains("truncated"), "{enc}: {err}");
    }
    let bytes = ply_ascii(
        "property float x\nproperty float y\nproperty float z\n",
        1,
        "1 2 3\n",
        "",
    );
    let mut lie = b"ply\nformat ascii 1.0\nelement junk 1000000000000\n".to_vec();
    lie.extend_from_slice(&bytes[b"ply\nformat ascii 1.0\n".len()..]);
    let err = read_as(&lie, Format::Ply(PlyEncoding::Ascii)).expect_err("property-less element");
    assert!(err.to_string().contains("truncated"), "{err}");
    // A count that overflows u64 (ply-rs's grammar would unwrap it).
    let bytes = b"ply\nformat ascii 1.0\nelement vertex 99999999999999999999999\nend_header\n";
    let err = read_as(bytes, Format::Ply(PlyEncoding::Ascii)).expect_err("overflow");
    assert!(err.to_string().contains("too large"), "{err}");
}

#[test]
fn ply_non_finite_and_empty() {
    let props = "property float x\nproperty float y\nproperty float z\n";
    // 1e39 overflows f32: an infinite coordinate.
    let bytes = ply_ascii(props, 2, "0 0 0\n1 1e39 1\n", "");
    let err = read_as(&bytes, Format::Ply(PlyEncoding::Ascii)).expect_err("inf");
    assert!(matches!(err, Error::NonFinite { index: 1, .. }), "{err}");
    let bytes = ply_ascii(props, 0, "", "");
    let err = read_as(&bytes, Format::Ply(PlyEncoding::Ascii)).expect_err("empty");
    assert!(
        matches!(&err, Error::EmptyCloud { what } if what == "mem.file"),
        "{err}"
    );
}

/// A PCN file exactly as the dataset ships it (Open3D's writer), first in ASCII.
const PCN_HEADER: &str = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\n\
                          TYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n";

fn pcn_points() -> Vec<Point3> {
    vec![
        [0.0123, -0.25, 0.5],
        [-0.125, 0.0625, 1e-7],
        [0.3, 0.2, -0.1],
    ]
}

#[test]
fn reads_pcn_exact_files() {
    let mut ascii = format!("{PCN_HEADER}DATA ascii\n");
    for p in pcn_points() {
        // Open3D prints with %.10g.
        ascii.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    let c = read_as(ascii.as_bytes(), Format::Pcd(PcdEncoding::Ascii)).expect("PCN ascii");
    assert_eq!(c, PointCloud::from_points(pcn_points()));

    let mut binary = format!("{PCN_HEADER}DATA binary\n").into_bytes();
    for p in pcn_points() {
        for v in p {
            binary.extend(v.to_le_bytes());
        }
    }
    let c = read_as(&binary, Format::Pcd(PcdEncoding::Binary)).expect("PCN binary");
    assert_eq!(c, PointCloud::from_points(pcn_points()));
}

#[test]
fn writes_pcn_style_headers() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("pcn.pcd");
    write_point_cloud_as(
        &path,
        &PointCloud::from_points(pcn_points()),
        Format::Pcd(PcdEncoding::Binary),
    )
    .expect("write");
    let bytes = bytes_of(&path);
    let header = format!("{PCN_HEADER}DATA binary\n");
    assert_eq!(&bytes[..header.len()], header.as_bytes());
    assert_eq!(bytes.len(), header.len() + 3 * 12);

    let path = dir.path().join("full.pcd");
    write_point_cloud_as(
        &path,
        &sample_cloud(2, true, true),
        Format::Pcd(PcdEncoding::Ascii),
    )
    .expect("write");
    let text = String::from_utf8(bytes_of(&path)).expect("ascii");
    assert!(text.contains(
        "FIELDS x y z normal_x normal_y normal_z rgb\nSIZE 4 4 4 4 4 4 4\nTYPE F F F F F F F\n"
    ));
    // PCL writes the packed colour as its integer bits.
    assert!(
        text.lines()
            .last()
            .expect("data")
            .ends_with(&format!(" {}", (1u32 << 16) | (7 << 8) | 254)),
        "{text}"
    );
}

#[test]
fn pcd_skips_other_fields_and_unpacks_rgb() {
    // PCL's PointXYZRGBNormal-like layout: padding `_` fields with COUNT, an intensity double.
    let header = "VERSION .7\nFIELDS x y z _ rgb intensity normal_x normal_y normal_z curvature\n\
                  SIZE 4 4 4 1 4 8 4 4 4 4\nTYPE F F F U F F F F F F\nCOUNT 1 1 1 4 1 1 1 1 1 1\n\
                  WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n";
    let mut b = header.as_bytes().to_vec();
    for (p, rgb, n) in [
        ([1f32, 2.0, 3.0], 0x00ff_8001u32, [0f32, 1.0, 0.0]),
        ([4.0, 5.0, 6.0], 0x0001_0203, [1.0, 0.0, 0.0]),
    ] {
        for v in p {
            b.extend(v.to_le_bytes());
        }
        b.extend([9, 9, 9, 9]);
        b.extend(f32::from_bits(rgb).to_le_bytes());
        b.extend(42.0f64.to_le_bytes());
        for v in n {
            b.extend(v.to_le_bytes());
        }
        b.extend(0.5f32.to_le_bytes());
    }
    let c = read_as(&b, Format::Pcd(PcdEncoding::Binary)).expect("PCL layout");
    assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    assert_eq!(c.colors, Some(vec![[255, 128, 1], [1, 2, 3]]));
    assert_eq!(c.normals, Some(vec![[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]));

    // The same in ASCII, with rgb written as the float whose bits are the colour (Open3D) on
    // one line and as PCL's integer on the other, and double/integer fields.
    let header =
        "FIELDS x y z rgb idx\nSIZE 8 8 8 4 2\nTYPE F F F F U\nWIDTH 2\nHEIGHT 1\nDATA ascii\n";
    let text = format!(
        "{header}1 2 3 {:e} 7\n\n4 5 6 {} 8\n",
        f32::from_bits(0x00ff_8001),
        0x0001_0203
    );
    let c = read_as(text.as_bytes(), Format::Pcd(PcdEncoding::Ascii)).expect("ascii rgb");
    assert_eq!(c.colors, Some(vec![[255, 128, 1], [1, 2, 3]]));
    assert_eq!(c.points[1], [4.0, 5.0, 6.0]);
}

#[test]
fn pcd_binary_compressed_is_field_major() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("c.pcd");
    let cloud = sample_cloud(500, true, true);
    write_point_cloud_as(&path, &cloud, Format::Pcd(PcdEncoding::BinaryCompressed)).expect("write");
    let bytes = bytes_of(&path);
    let start = bytes
        .windows(23)
        .position(|w| w == b"DATA binary_compressed\n")
        .expect("DATA line")
        + 23;
    let word =
        |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as usize;
    let (compressed, raw) = (word(start), word(start + 4));
    assert_eq!(raw, 500 * 7 * 4);
    assert_eq!(bytes.len(), start + 8 + compressed);
    let data = lzf::decompress(&bytes[start + 8..], raw).expect("valid LZF");
    // Field-major: the first 500 floats are the x coordinates.
    let x1 = f32::from_le_bytes(data[4..8].try_into().expect("4 bytes"));
    assert_eq!(x1, cloud.points[1][0]);
    assert_eq!(read_point_cloud(&path).expect("read"), cloud);

    // A hand-made stream as liblzf encodes three 1.0f32: a literal run of its 4 bytes, then an
    // 8-byte back-reference 4 bytes back.
    let header = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary_compressed\n";
    let mut b = header.as_bytes().to_vec();
    let stream = [0x03, 0, 0, 0x80, 0x3f, 0xc0, 0x03];
    b.extend((stream.len() as u32).to_le_bytes());
    b.extend(12u32.to_le_bytes());
    b.extend(stream);
    let c = read_as(&b, Format::Pcd(PcdEncoding::BinaryCompressed)).expect("hand-made");
    assert_eq!(c.points, vec![[1.0, 1.0, 1.0]]);
}

#[test]
fn pcd_errors() {
    let bin = |points: usize, data: &[u8]| {
        let mut b = format!(
            "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH {points}\nHEIGHT 1\nPOINTS {points}\nDATA binary\n"
        )
        .into_bytes();
        b.extend_from_slice(data);
        b
    };
    let f = Format::Pcd(PcdEncoding::Binary);
    let err = read_as(&bin(3, &[0; 20]), f).expect_err("truncated");
    assert!(err.to_string().contains("truncated"), "{err}");
    let err = read_as(&bin(usize::MAX / 2, &[0; 20]), f).expect_err("huge");
    assert!(err.to_string().contains("truncated"), "{err}");
    assert!(matches!(
        read_as(&bin(0, &[]), f),
        Err(Error::EmptyCloud { .. })
    ));
    let mut nan = vec![0u8; 24];
    nan[16..20].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(matches!(
        read_as(&bin(2, &nan), f),
        Err(Error::NonFinite { index: 1, .. })
    ));

    let no_z = "FIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2\n";
    let err = read_as(no_z.as_bytes(), f).expect_err("no z");
    assert!(
        matches!(err, Error::Format { .. }) && err.to_string().contains("`z`"),
        "{err}"
    );
    let half = "FIELDS x y z\nSIZE 2 2 2\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
    assert!(matches!(
        read_as(half.as_bytes(), f),
        Err(Error::Unsupported { .. })
    ));
    let short = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 2\nDATA ascii\n1 2 3\n4 5\n";
    let err = read_as(short.as_bytes(), f).expect_err("short line");
    assert!(err.to_string().contains("data line 2"), "{err}");
}

fn npy_bytes(descr: &str, fortran: bool, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut dict = format!(
        "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
        if fortran { "True" } else { "False" }
    );
    while !(10 + dict.len() + 1).is_multiple_of(64) {
        dict.push(' ');
    }
    dict.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((dict.len() as u16).to_le_bytes());
    b.extend(dict.as_bytes());
    b.extend_from_slice(data);
    b
}

#[test]
fn npy_reads_f4_f8_c_and_fortran() {
    let values = [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0];
    let f4: Vec<u8> = values
        .iter()
        .flat_map(|&v| (v as f32).to_le_bytes())
        .collect();
    let f8: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let f8be: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    let c = |b: Vec<u8>| read_as(&b, Format::Npy).expect("npy").points;
    let rows = vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]];
    assert_eq!(c(npy_bytes("<f4", false, "(2, 3)", &f4)), rows);
    assert_eq!(c(npy_bytes("<f8", false, "(2, 3)", &f8)), rows);
    assert_eq!(c(npy_bytes(">f8", false, "(2, 3)", &f8be)), rows);
    // Fortran order stores column after column: x0 x1 y0 y1 z0 z1.
    assert_eq!(
        c(npy_bytes("<f4", true, "(2, 3)", &f4)),
        vec![[1.0, 3.0, 5.0], [2.0, 4.0, 6.0]]
    );
}

#[test]
fn npy_errors_name_shape_and_dtype() {
    let err =
        read_as(&npy_bytes("<f4", false, "(3, 2)", &[0; 24]), Format::Npy).expect_err("[N, 2]");
    assert!(
        matches!(err, Error::Unsupported { .. }) && err.to_string().contains("[3, 2]"),
        "{err}"
    );
    let err = read_as(&npy_bytes("|i1", false, "(2, 3)", &[0; 6]), Format::Npy).expect_err("int8");
    assert!(
        matches!(err, Error::Unsupported { .. }) && err.to_string().contains("|i1"),
        "{err}"
    );
    let err = read_as(
        &npy_bytes("<f4", false, "(1000000000000, 3)", &[0; 24]),
        Format::Npy,
    )
    .expect_err("lie");
    assert!(err.to_string().contains("truncated"), "{err}");
    let err = read_as(&npy_bytes("<f4", false, "(0, 3)", &[]), Format::Npy).expect_err("empty");
    assert!(matches!(err, Error::EmptyCloud { .. }), "{err}");
    // Shapes whose product overflows u64 (npyz would panic computing it).
    let err = read_as(
        &npy_bytes("<f4", false, "(4294967296, 4294967296, 3)", &[]),
        Format::Npy,
    )
    .expect_err("overflow");
    assert!(matches!(err, Error::Unsupported { .. }), "{err}");
}

#[test]
fn xyz_reads_separators_comments_and_normals() {
    let text = "# scan\n\n1 2 3\n4,5 , 6 # trailing\n\t7\t8\t9\r\n";
    let c = read_as(text.as_bytes(), Format::Xyz).expect("xyz");
    assert_eq!(
        c.points,
        vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]]
    );
    assert_eq!(c.normals, None);
    let c = read_as(b"1 2 3 0 0 1\n4 5 6 1 0 0", Format::Xyz).expect("six columns");
    assert_eq!(c.normals, Some(vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]));
}

#[test]
fn xyz_errors_carry_line_numbers() {
    let err = read_as(b"1 2 3\n# c\n4 5 6 7\n", Format::Xyz).expect_err("4 columns");
    assert!(
        err.to_string().contains("line 3") && err.to_string().contains("line 1 has 3"),
        "{err}"
    );
    let err = read_as(b"1 2 3\n1 two 3\n", Format::Xyz).expect_err("not a number");
    assert!(
        err.to_string().contains("line 2") && err.to_string().contains("`two`"),
        "{err}"
    );
    let err = read_as(b"1 2\n", Format::Xyz).expect_err("2 columns");
    assert!(matches!(err, Error::Format { .. }), "{err}");
    assert!(matches!(
        read_as(b"1 nan 3\n", Format::Xyz),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        read_as(b"# nothing\n\n", Format::Xyz),
        Err(Error::EmptyCloud { .. })
    ));
    assert!(matches!(
        read_as(b"1 2 \xff\n", Format::Xyz),
        Err(Error::Format { .. })
    ));
}

#[test]
fn io_errors_name_the_path() {
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = dir.path().join("missing.ply");
    let err = read_point_cloud(&missing).expect_err("missing");
    assert!(
        matches!(&err, Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
    );
    assert!(err.to_string().contains("missing.ply"), "{err}");
    let err = write_point_cloud(
        dir.path().join("no/such/dir/out.ply"),
        &sample_cloud(3, false, false),
    )
    .expect_err("no dir");
    assert!(
        matches!(err, Error::Io { .. }) && err.to_string().contains("out.ply"),
        "{err}"
    );
}

#[test]
fn failed_writes_leave_the_target_alone() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("keep.xyz");
    std::fs::write(&path, b"old").expect("seed");

    let mut nan = sample_cloud(4, false, false);
    nan.points[2][1] = f32::NAN;
    let err = write_point_cloud(&path, &nan).expect_err("NaN");
    assert!(matches!(err, Error::NonFinite { index: 2, .. }), "{err}");

    let mut short = sample_cloud(4, true, false);
    short.normals.as_mut().expect("normals").pop();
    assert!(matches!(
        write_point_cloud(&path, &short),
        Err(Error::InvalidArgument {
            name: "normals",
            ..
        })
    ));
    let mut colors = sample_cloud(4, false, true);
    colors.colors.as_mut().expect("colors").push([0; 3]);
    assert!(matches!(
        write_point_cloud(&path, &colors),
        Err(Error::InvalidArgument { name: "colors", .. })
    ));
    assert!(matches!(
        write_point_cloud(&path, &PointCloud::default()),
        Err(Error::EmptyCloud { .. })
    ));

    let err = write_atomic(&path, |w| {
        w.write_all(b"partial").map_err(|e| Error::io(&path, e))?;
        Err(Error::invalid("test", "fails midway"))
    })
    .expect_err("callback error");
    assert!(matches!(err, Error::InvalidArgument { name: "test", .. }));
    assert_eq!(bytes_of(&path), b"old");
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .expect("list")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["keep.xyz".to_owned()]);

    // A successful write replaces the file.
    write_point_cloud(&path, &sample_cloud(1, false, false)).expect("write");
    assert_eq!(read_point_cloud(&path).expect("read").len(), 1);
}

#[test]
fn write_atomic_needs_a_file_name() {
    let err = write_atomic(Path::new("/"), |_| Ok(())).expect_err("no file name");
    assert!(matches!(err, Error::InvalidArgument { name: "path", .. }));
}

#[test]
fn temp_names_parse_to_their_target_and_writer() {
    assert_eq!(temp_file_target(".a.ply.tmp-12-0"), Some(("a.ply", 12)));
    // The trainer's optimiser files used to have no counter.
    assert_eq!(
        temp_file_target(".optim-0000000004.safetensors.tmp-99"),
        Some(("optim-0000000004.safetensors", 99))
    );
    // A target may itself hold ".tmp-".
    assert_eq!(temp_file_target("..tmp-x.tmp-7-1"), Some((".tmp-x", 7)));
    for other in [
        "a.ply",
        "a.ply.tmp-12-0",
        ".a.ply.tmp-",
        ".a.ply.tmp-12-",
        ".a.ply.tmp-x-0",
        ".a.ply.tmp-12-0-1",
        "..tmp-1-0",
    ] {
        assert_eq!(temp_file_target(other), None, "{other}");
    }
}

#[test]
#[cfg(unix)]
fn stale_temporary_files_of_dead_writers_go_and_live_ones_stay() {
    let dir = tempfile::tempdir().expect("tempdir");
    // No process has this id (Linux caps PIDs at 2^22); this process and its parent are alive.
    let dead = ".a.ply.tmp-2147483647-0";
    let dead_other = ".b.ply.tmp-2147483647-3";
    let mine = format!(".a.ply.tmp-{}-1", std::process::id());
    let parent = format!(".a.ply.tmp-{}-2", std::os::unix::process::parent_id());
    let kept = ["a.ply", "notes.tmp-1", "sub"];
    for name in [dead, dead_other, &mine, &parent, "a.ply", "notes.tmp-1"] {
        std::fs::write(dir.path().join(name), b"x").expect("write");
    }
    std::fs::create_dir(dir.path().join("sub")).expect("mkdir");
    std::fs::write(dir.path().join("sub").join(dead), b"x").expect("write");
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    // Only the targets asked for, only this folder.
    let removed = remove_stale_temps(dir.path(), |t| t == "a.ply").expect("clean");
    assert_eq!(removed, vec![dir.path().join(dead)]);
    let mut expected: Vec<String> = [dead_other, &mine, &parent]
        .iter()
        .map(ToString::to_string)
        .chain(kept.iter().map(ToString::to_string))
        .collect();
    expected.sort();
    assert_eq!(names(dir.path()), expected);
    // The whole tree.
    let mut removed = remove_stale_temps_under(dir.path()).expect("clean");
    removed.sort();
    assert_eq!(
        removed,
        vec![
            dir.path().join(dead_other),
            dir.path().join("sub").join(dead)
        ]
    );
    assert!(names(&dir.path().join("sub")).is_empty());
    assert!(names(dir.path()).contains(&mine) && names(dir.path()).contains(&parent));
    // A folder that does not exist has nothing stale.
    assert!(remove_stale_temps_under(&dir.path().join("none"))
        .expect("nothing")
        .is_empty());
}

fn arb_cloud() -> impl Strategy<Value = PointCloud> {
    let coord = prop_oneof![
        -1e6f32..1e6f32,
        -1.0f32..1.0f32,
        Just(0.0f32),
        Just(-0.0f32),
        Just(f32::MAX),
        Just(f32::MIN_POSITIVE),
        Just(1e-40f32), // subnormal
    ];
    (1usize..40, any::<bool>(), any::<bool>())
        .prop_flat_map(move |(n, has_n, has_c)| {
            let p = proptest::collection::vec([coord.clone(), coord.clone(), coord.clone()], n);
            let nr = proptest::collection::vec([-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0], n);
            let c = proptest::collection::vec(any::<[u8; 3]>(), n);
            (p, nr, c, Just(has_n), Just(has_c))
        })
        .prop_map(|(points, nr, c, has_n, has_c)| PointCloud {
            points,
            points_f64: None,
            normals: has_n.then_some(nr),
            colors: has_c.then_some(c),
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_clouds_round_trip(cloud in arb_cloud(), which in 0usize..8) {
        let format = ALL_FORMATS[which];
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(format!("p.{}", ext(format)));
        write_point_cloud_as(&path, &cloud, format).expect("write");
        let back = read_point_cloud(&path).expect("read");
        // -0.0 == 0.0 under PartialEq; compare bits for the coordinates.
        let bits = |c: &PointCloud| c.points.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
        let want = kept(&cloud, format);
        prop_assert_eq!(bits(&back), bits(&want));
        prop_assert_eq!(back, want);
    }
}

// ------------------------------------------------------------ float64 coordinates

/// A cloud around `offset` (UTM-like coordinates) with sub-millimetre detail float32 loses.
fn far_cloud(n: usize, offset: f64) -> PointCloud {
    let exact: Vec<Point3d> = (0..n)
        .map(|i| {
            let t = i as f64;
            [
                offset + 0.123_456_789 * t,
                -offset + (t * 0.37).sin() * 1e-3,
                0.5 * offset + 1e-4 / (t + 1.0),
            ]
        })
        .collect();
    PointCloud::from_points_f64(exact)
}

#[test]
fn float64_clouds_round_trip_exactly_in_every_format() {
    let dir = tempfile::tempdir().expect("tempdir");
    for offset in [1e6, 1e7] {
        for format in ALL_FORMATS {
            for normals in [false, true] {
                let mut cloud = far_cloud(29, offset);
                if normals {
                    cloud.normals = Some(vec![[0.0, 0.6, -0.8]; 29]);
                }
                let path = dir.path().join(format!(
                    "f64-{offset}-{}-{normals}.{}",
                    format.name(),
                    ext(format)
                ));
                write_point_cloud_as(&path, &cloud, format).expect("write");
                let back = read_point_cloud(&path).expect("read back");
                // Every digit survives: float32 would have moved points by up to 0.03 (1e6)
                // or 0.5 (1e7).
                assert_eq!(
                    back.points_f64,
                    cloud.points_f64,
                    "{} at {offset}",
                    format.name()
                );
                assert_eq!(back, kept(&cloud, format), "{} at {offset}", format.name());
            }
        }
    }
}

#[test]
fn float64_is_what_the_file_declares() {
    let dir = tempfile::tempdir().expect("tempdir");
    let far = far_cloud(4, 1e6);
    let ply = dir.path().join("a.ply");
    write_point_cloud_as(&ply, &far, Format::Ply(PlyEncoding::Ascii)).expect("write");
    let text = String::from_utf8_lossy(&bytes_of(&ply)).into_owned();
    assert!(
        text.contains("property double x\n") && text.contains("property double z\n"),
        "{text}"
    );
    let pcd = dir.path().join("a.pcd");
    write_point_cloud_as(&pcd, &far, Format::Pcd(PcdEncoding::Ascii)).expect("write");
    let text = String::from_utf8_lossy(&bytes_of(&pcd)).into_owned();
    assert!(text.contains("\nSIZE 8 8 8\nTYPE F F F\n"), "{text}");
    let npy = dir.path().join("a.npy");
    write_point_cloud(&npy, &far).expect("write");
    assert!(String::from_utf8_lossy(&bytes_of(&npy)).contains("'descr': '<f8'"));

    // float32 files stay float32, whatever their magnitude.
    let near = sample_cloud(5, false, false);
    for format in ALL_FORMATS {
        let path = dir.path().join(format!("near.{}", ext(format)));
        write_point_cloud_as(&path, &near, format).expect("write");
        let back = read_point_cloud(&path).expect("read");
        assert!(!back.is_f64(), "{}", format.name());
    }

    // A declared double is float64 even when its values would fit float32.
    let bytes = ply_ascii(
        "property double x\nproperty double y\nproperty double z\n",
        1,
        "1.5 -2 3\n",
        "",
    );
    let c = read_as(&bytes, Format::Ply(PlyEncoding::Ascii)).expect("ply");
    assert_eq!(c.points_f64, Some(vec![[1.5, -2.0, 3.0]]));
    let c = read_as(&npy_bytes("<f8", false, "(1, 3)", &[0u8; 24]), Format::Npy).expect("npy");
    assert!(c.is_f64());
}

#[test]
fn xyz_text_is_float64_when_float32_would_lose_digits() {
    let read = |text: &str| read_as(text.as_bytes(), Format::Xyz).expect("xyz");
    // Survey coordinates: 512345.678 is float32 512345.6875.
    let c = read("512345.678 4123456.789 123.456\n512345.679 4123456.790 123.457\n");
    assert_eq!(
        c.points_f64,
        Some(vec![
            [512_345.678, 4_123_456.789, 123.456],
            [512_345.679, 4_123_456.79, 123.457]
        ])
    );
    assert_eq!(f64::from(c.points[0][0]), 512_345.687_5);
    // Values as float32 prints them (gascn's own XYZ, shortest round-trip) stay float32.
    assert!(!read("0.1 0.33333334 1e-3\n16777216 -0 3.4028235e38\n").is_f64());
}

#[test]
fn a_cloud_whose_points_moved_without_points_f64_is_not_written() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut cloud = far_cloud(6, 1e6);
    for p in &mut cloud.points {
        p[0] += 1.0;
    }
    let path = dir.path().join("stale.ply");
    let err = write_point_cloud(&path, &cloud).expect_err("stale points_f64");
    assert!(err.to_string().contains("points_f64"), "{err}");
    assert!(!path.exists());
    // Moving them through the setters keeps the two in step.
    let moved: Vec<Point3> = cloud.points.clone();
    cloud.set_points(moved);
    write_point_cloud(&path, &cloud).expect("write");
    assert!(!read_point_cloud(&path).expect("read").is_f64());
}
