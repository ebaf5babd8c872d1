//! With the `train` feature, make test binaries find libtorch at run time: torch-sys's rpath does not
//! reach the final link (BUILD-NOTES), so pass the directory it reports as an rpath.
fn main() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
