//! Embeds the commit lierl is built from (and whether its sources differed from it) into the
//! binary: a job's provenance names the code that ran, not the checkout's HEAD at run time.

include!("python_workers/orientation/build_git.rs");

fn main() {
    let dir = std::path::PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let (commit, dirty, tree) = git_build_info(&dir, &["src", "build.rs", "Cargo.toml", "Cargo.lock"]);
    println!("cargo:rustc-env=LIERL_BUILD_COMMIT={commit}");
    println!("cargo:rustc-env=LIERL_BUILD_DIRTY={dirty}");
    println!("cargo:rustc-env=LIERL_BUILD_SOURCE_TREE={tree}");
}
