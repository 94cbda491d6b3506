//! Links libmujoco, compiles the C shim (error handlers, guarded calls) and, with the `bindgen`
//! feature, regenerates the bindings into OUT_DIR.

fn main() {
    println!("cargo:rustc-link-lib=mujoco");
    println!("cargo:rerun-if-changed=csrc/shim.c");
    if !std::path::Path::new("/usr/include/mujoco/mujoco.h").exists() {
        println!(
            "cargo:warning=MuJoCo headers not found in /usr/include/mujoco: \
             install Debian's libmujoco-dev (scripts/setup.sh does)"
        );
    }
    cc::Build::new()
        .file("csrc/shim.c")
        .flag_if_supported("-std=c11")
        .opt_level(2)
        .compile("mpcfolio_mujoco_shim");
    #[cfg(feature = "bindgen")]
    generate_bindings();
}

#[cfg(feature = "bindgen")]
fn generate_bindings() {
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("bindings.rs");
    bindgen::Builder::default()
        .header("/usr/include/mujoco/mujoco.h")
        .allowlist_function("mj_.*|mju_.*")
        .allowlist_type("mj.*")
        .allowlist_var("mj.*|mju_user_.*")
        .blocklist_function("mjr_.*|mjv_.*|mjui_.*")
        .blocklist_type("mjr.*|mjv.*|mjui.*|mjUI.*")
        .layout_tests(true)
        .derive_default(false)
        .generate()
        .expect("bindgen failed on mujoco.h")
        .write_to_file(out)
        .expect("cannot write bindings");
}
