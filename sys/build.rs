//! Generates bindings to OpenNI2's C API. No logic lives in this crate.
use std::env;
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rerun-if-changed=build.rs");
    let lib = match pkg_config::Config::new().probe("libopenni2") {
        Ok(lib) => lib,
        Err(e) => {
            // A plain message and a failing exit status (a panic would add a backtrace).
            eprintln!(
                "openni2-sys: OpenNI2 development files are missing: install the Debian \
                 package `libopenni2-dev` (apt-get install -y libopenni2-dev pkg-config \
                 libclang-dev).\n\npkg-config could not find `libopenni2`: {e}"
            );
            println!(
                "cargo:warning=OpenNI2 not found: install the Debian package `libopenni2-dev`"
            );
            std::process::exit(1);
        }
    };
    let mut builder = bindgen::Builder::default()
        .header("wrapper.h")
        // OniCTypes.h uses C++-only typedefs (`typedef _OniDevice* OniDeviceHandle`).
        .clang_arg("-x")
        .clang_arg("c++")
        .allowlist_function("oni.*")
        .allowlist_type("Oni.*")
        .allowlist_type("_Oni.*")
        .allowlist_var("ONI_.*")
        .allowlist_type("ONI_.*")
        .derive_default(true)
        .derive_debug(true)
        .layout_tests(false)
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()));
    for p in &lib.include_paths {
        builder = builder.clang_arg(format!("-I{}", p.display()));
    }
    let bindings = builder
        .generate()
        .expect("bindgen failed on OniCAPI.h (is libclang-dev installed?)");
    let out = PathBuf::from(env::var("OUT_DIR").unwrap()).join("bindings.rs");
    bindings.write_to_file(out).expect("writing bindings");
}
