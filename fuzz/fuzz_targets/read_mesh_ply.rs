//! libFuzzer target: the PLY mesh reader must return (Ok or Err) on any input, never panic, and
//! an `Ok` mesh must be valid and non-empty.
#![no_main]

use std::path::Path;

use gascn_core::mesh::{read_mesh_bytes, MeshFormat};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = read_mesh_bytes(data, MeshFormat::Ply, Path::new("fuzz.ply")) {
        assert!(!mesh.is_empty(), "Ok with no triangles");
        assert!(mesh.validate().is_ok(), "Ok with an invalid mesh");
    }
});
