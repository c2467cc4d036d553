//! libFuzzer target: the PLY reader must return (Ok or Err) on any input, never panic.
#![no_main]

use std::path::Path;

use gascn_core::io::{read_point_cloud_bytes, Format, PlyEncoding};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = read_point_cloud_bytes(
        data,
        Format::Ply(PlyEncoding::BinaryLittleEndian),
        Path::new("fuzz.ply"),
    );
});
