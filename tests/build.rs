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
    println!("cargo::rustc-check-cfg=cfg(pil_cost)");
    for var in [
        "COMCAL_FIRMWARE_ELF",
        "COMCAL_FIRMWARE_ELF_F64",
        "COMCAL_COST_ELF",
        "CI",
    ] {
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
    // The meter check needs the `cost` build of the firmware, which
    // `.ci/fsw-cost` builds and whose measure phase runs it in CI (the
    // README's `cargo test` in CI is not given that ELF).
    if given("COMCAL_COST_ELF") {
        println!("cargo::rustc-cfg=pil_cost");
    }
}
