//! Run-time search paths of the `robocraft` binary for MuJoCo's shared
//! library (`libmujoco.so.3.17.0`, linked dynamically by mujoco-rs), on top
//! of `.cargo/config.toml`'s paths relative to `target/<profile>/`:
//!
//! - `$ORIGIN`: the library beside the binary, where `scripts/install.sh`
//!   puts it (`PREFIX/lib/robocraft/`);
//! - this checkout's `.mujoco/lib`, as an absolute path: a binary copied out
//!   of `target/` or installed by `cargo install --path .` finds the
//!   library while the checkout stays where it was built.

fn main() {
    let root = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    println!("cargo:rustc-link-arg-bins=-Wl,-rpath,$ORIGIN:{root}/.mujoco/lib");
    println!("cargo:rerun-if-changed=build.rs");
}
