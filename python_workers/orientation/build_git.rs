// The code's identity at build time, for provenance: the git commit of the checkout, whether the
// crate's own sources differ from it, and the git tree hash of those sources (equal trees mean
// equal code, whatever the commit). Shared by lierl's build.rs and the orientation crate's
// (`include!`d: build scripts cannot share a module otherwise).

/// (commit, dirty, tree) of `paths` (relative to the repository root) in the checkout holding
/// `dir`; "unknown" where there is no git or no checkout (a source archive).
fn git_build_info(dir: &std::path::Path, paths: &[&str]) -> (String, bool, String) {
    let git = |args: &[&str]| -> Option<String> {
        let out = std::process::Command::new("git").current_dir(dir).args(args).output().ok()?;
        out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    let Some(root) = git(&["rev-parse", "--show-toplevel"]) else {
        return ("unknown".into(), false, "unknown".into());
    };
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let mut status = vec!["-C", root.as_str(), "status", "--porcelain", "--untracked-files=no", "--"];
    status.extend_from_slice(paths);
    let dirty = git(&status).is_some_and(|s| !s.is_empty());
    let spec = format!("HEAD:{}", paths[0]);
    let tree = git(&["-C", root.as_str(), "rev-parse", spec.as_str()]).unwrap_or_else(|| "unknown".into());
    // Rebuild when a commit is made or checked out (logs/HEAD grows on both) or the index changes.
    if let Some(git_dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        for file in ["logs/HEAD", "HEAD", "index"] {
            println!("cargo:rerun-if-changed={git_dir}/{file}");
        }
    }
    for path in paths {
        println!("cargo:rerun-if-changed={root}/{path}");
    }
    (commit, dirty, tree)
}
