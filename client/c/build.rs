//! Export only the library's own functions. rustc exports every `#[no_mangle]` function of a
//! cdylib's dependencies too, and iceoryx2 has one (`__internal_default_logger`, how it picks
//! its logger at link time). `--exclude-libs ALL` keeps the symbols of the linked archives
//! (the dependencies' rlibs) out of the dynamic symbol table; this crate's own functions are
//! not in an archive, so they stay exported.
fn main() {
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if os == "linux" {
        println!("cargo:rustc-cdylib-link-arg=-Wl,--exclude-libs,ALL");
    }
}
