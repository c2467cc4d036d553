//! gascn-core's build script: the shared rpath arguments (`build-support/rpath.rs`), and the
//! libtorch calls that tch does not bind (`csrc/shim.cpp`, used through `src/shim.rs`), compiled
//! against the same libtorch headers torch-sys builds its own wrapper with.
//!
//! torch-sys (`links = "tch"`) exports its library folder as `DEP_TCH_LIBTORCH_LIB`; the
//! headers sit beside it in `include/` (a libtorch download and the `torch` wheel alike). The
//! C++ ABI follows torch-sys: `LIBTORCH_CXX11_ABI`, default 1 (every `torch` 2.x wheel).

#[allow(dead_code)] // its `main` is the other crates' build script
#[path = "../../build-support/rpath.rs"]
mod rpath;

use std::path::PathBuf;

fn main() {
    rpath::emit();
    println!("cargo:rerun-if-changed=csrc/shim.cpp");
    println!("cargo:rerun-if-env-changed=LIBTORCH_CXX11_ABI");
    let lib = PathBuf::from(
        std::env::var("DEP_TCH_LIBTORCH_LIB")
            .expect("torch-sys exports DEP_TCH_LIBTORCH_LIB (its links = \"tch\")"),
    );
    let root = lib.parent().expect("libtorch's lib folder has a parent");
    let abi = std::env::var("LIBTORCH_CXX11_ABI").unwrap_or_else(|_| "1".to_owned());
    cc::Build::new()
        .cpp(true)
        .pic(true)
        .std("c++20") // libtorch 2.15's headers need it (std::construct_at)
        // A system include: its headers' own warnings are not ours.
        .flag("-isystem")
        .flag(root.join("include"))
        .define("_GLIBCXX_USE_CXX11_ABI", abi.as_str())
        .define("GLOG_USE_GLOG_EXPORT", None)
        .file("csrc/shim.cpp")
        .compile("gascn_shim");
}
