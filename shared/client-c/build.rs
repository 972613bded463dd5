//! The shared library's soname: `libtrolley.so.0` (the ABI major), whatever cargo names the file.
fn main() {
    println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libtrolley.so.0");
}
