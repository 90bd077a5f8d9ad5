//! The processor-in-the-loop tests (`tests/pil_qemu.rs`) need QEMU and a
//! firmware ELF built beforehand (`.ci/pil`). Where no ELF is given they are
//! compiled as ignored, so that `cargo test` reports them as not run rather
//! than as passed. Where one is given, or under CI (`CI` set), they run and
//! fail if QEMU or the ELF is missing: CI never skips them silently.

fn given(var: &str) -> bool {
    std::env::var_os(var).is_some_and(|v| !v.is_empty())
}

fn main() {
    println!("cargo::rustc-check-cfg=cfg(pil)");
    println!("cargo::rustc-check-cfg=cfg(pil_f64)");
    for var in ["COMCAL_FIRMWARE_ELF", "COMCAL_FIRMWARE_ELF_F64", "CI"] {
        println!("cargo::rerun-if-env-changed={var}");
    }
    if given("COMCAL_FIRMWARE_ELF") || given("CI") {
        println!("cargo::rustc-cfg=pil");
    }
    // The f64 build is optional even in CI (`.ci/pil` builds it; a plain
    // `CI=1 cargo test` with the f32 ELF only does not need it).
    if given("COMCAL_FIRMWARE_ELF_F64") {
        println!("cargo::rustc-cfg=pil_f64");
    }
}
