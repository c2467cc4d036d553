//! Shared build script of every crate that produces a binary linked to libtorch (the CLI, the
//! Python extension, gascn-core's own tests and benches).
//!
//! `torch-sys` (`links = "tch"`) exports its library folder as `DEP_TCH_LIBTORCH_LIB` to crates
//! that depend on it directly; we put that folder on the runtime search path so no binary needs
//! `LD_LIBRARY_PATH`. `GASCN_RPATH_ORIGIN` adds a path relative to the binary's own folder (the
//! wheel uses `$ORIGIN/../torch/lib`: the extension sits in `site-packages/gascn/`, torch beside it).
fn main() {
    println!("cargo:rerun-if-env-changed=GASCN_RPATH_ORIGIN");
    if let Ok(rel) = std::env::var("GASCN_RPATH_ORIGIN") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,$ORIGIN/{rel}");
    }
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    // libtorch's libraries load their CUDA/OpenMP companions through their own RUNPATH; the
    // old-style DT_RPATH lets that chain resolve from our binary too.
    println!("cargo:rustc-link-arg=-Wl,--disable-new-dtags");
}
