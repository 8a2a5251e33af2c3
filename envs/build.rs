//! With the `mujoco` feature, the test and bench binaries find libmujoco where they were
//! linked against it, without LD_LIBRARY_PATH. With `atari`, ALE (a static C++ library
//! from ale-sys, which does not say so itself) needs the C++ runtime.

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some()
        && let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR")
    {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
    if std::env::var_os("CARGO_FEATURE_ATARI").is_some() {
        println!("cargo::rustc-link-lib=stdc++");
    }
}
