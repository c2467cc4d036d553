//! libFuzzer target: the XYZ reader must return (Ok or Err) on any input, never panic.
#![no_main]

use std::path::Path;

use gascn_core::io::{read_point_cloud_bytes, Format};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = read_point_cloud_bytes(data, Format::Xyz, Path::new("fuzz.xyz"));
});
