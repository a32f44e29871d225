//! Embeds the commit and source tree the wheel is built from (`lierl_orientation.BUILD`), so a
//! worker can tell whether the installed wheel matches the sources beside it.

include!("build_git.rs");

fn main() {
    let dir = std::path::PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let (commit, dirty, tree) = git_build_info(&dir, &["python_workers/orientation"]);
    println!("cargo:rustc-env=LIERL_ORIENTATION_COMMIT={commit}");
    println!("cargo:rustc-env=LIERL_ORIENTATION_DIRTY={dirty}");
    println!("cargo:rustc-env=LIERL_ORIENTATION_TREE={tree}");
}
