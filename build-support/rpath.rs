//! Shared build script of every crate that produces a binary linked to libtorch (the CLI, the
//! Python extension, gascn-core's own tests and benches).
//!
//! `torch-sys` (`links = "tch"`) exports its library folder as `DEP_TCH_LIBTORCH_LIB` to crates
//! that depend on it directly; we put that folder on the runtime search path so no binary needs
//! `LD_LIBRARY_PATH`. `GASCN_RPATH_ORIGIN` adds a path relative to the binary's own folder, first.
//! The Python extension (`gascn-py`) defaults it to `../torch/lib`: the extension sits in
//! `site-packages/gascn/`, the `torch` wheel's libtorch beside it in `site-packages/torch/lib`,
//! so any wheel built from this tree (`scripts/wheel`, `maturin build`, `pip install .`) finds
//! libtorch wherever it is installed. Set `GASCN_RPATH_ORIGIN` to another relative path to
//! change it, or to an empty string for none.
//!
//! gascn-core's own build script (`crates/gascn-core/build.rs`) includes this file as a module
//! and calls [`emit`] beside compiling its C++ shim.
fn main() {
    emit();
}

/// Prints the rpath link arguments.
pub fn emit() {
    println!("cargo:rerun-if-env-changed=GASCN_RPATH_ORIGIN");
    let origin = match std::env::var("GASCN_RPATH_ORIGIN") {
        Ok(rel) => Some(rel),
        Err(_) if std::env::var("CARGO_PKG_NAME").as_deref() == Ok("gascn-py") => {
            Some("../torch/lib".to_owned())
        }
        Err(_) => None,
    };
    if let Some(rel) = origin.filter(|r| !r.is_empty()) {
        println!("cargo:rustc-link-arg=-Wl,-rpath,$ORIGIN/{rel}");
    }
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    // libtorch's libraries load their CUDA/OpenMP companions through their own RUNPATH; the
    // old-style DT_RPATH lets that chain resolve from our binary too.
    println!("cargo:rustc-link-arg=-Wl,--disable-new-dtags");
}
