//! libFuzzer target: the PCD reader must return (Ok or Err) on any input, never panic.
#![no_main]

use std::path::Path;

use gascn_core::io::{read_point_cloud_bytes, Format, PcdEncoding};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = read_point_cloud_bytes(
        data,
        Format::Pcd(PcdEncoding::Binary),
        Path::new("fuzz.pcd"),
    );
});
