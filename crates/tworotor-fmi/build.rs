//! Compiles the FMI 2 logger shim (C-variadic, which stable Rust cannot define; see shim.c).

fn main() {
    println!("cargo:rerun-if-changed=shim.c");
    cc::Build::new()
        .file("shim.c")
        .warnings(true)
        .compile("tworotor_fmi_shim");
}
