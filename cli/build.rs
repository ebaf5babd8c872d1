//! With the `train` feature the trainer links libtorch from the venv's torch wheel; torch-sys's rpath does
//! not reach the final link (BUILD-NOTES), so pass the directory it reports as an rpath.
fn main() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg-bin=lanechange-train=-Wl,-rpath,{dir}");
    }
}
