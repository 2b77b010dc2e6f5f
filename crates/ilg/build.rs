// With the `stack` feature, the binaries find MuJoCo where `scripts/setup-stack` put it: the
// link directory is baked in as an rpath and as `ILG_STACK_LIB_DIR`, so the built program
// needs no environment variables at run time.

fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_STACK").is_none() {
        return;
    }
    let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") else {
        println!(
            "cargo:warning=the stack feature needs MUJOCO_DYNAMIC_LINK_DIR (run scripts/setup-stack)"
        );
        return;
    };
    println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    println!("cargo:rustc-env=ILG_STACK_LIB_DIR={dir}");
}
