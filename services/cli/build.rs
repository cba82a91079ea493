//! Records the commit the binary is built from, as `SOCIALSTAR_BUILD_COMMIT`, so that a
//! checkpoint names the code that trained it wherever the binary later runs (a deployed learner
//! has no checkout, or the wrong one). `-dirty` marks a build from uncommitted tracked changes.
//! A build without git (the Docker source stage) takes `SOCIALSTAR_GIT_COMMIT` from its
//! environment; with neither, the binary records no commit.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    println!("cargo:rerun-if-env-changed=SOCIALSTAR_GIT_COMMIT");
    let given = std::env::var("SOCIALSTAR_GIT_COMMIT").ok().filter(|c| !c.is_empty() && c != "unknown");
    let commit = given.or_else(|| {
        let head = git(&["rev-parse", "HEAD"])?;
        // Re-run when HEAD moves, the index changes, or a tracked source changes (a dirty state
        // comes and goes with them); target/ is not watched, so builds do not re-run it.
        for path in ["HEAD", "index", "refs"] {
            if let Some(p) = git(&["rev-parse", "--git-path", path]) {
                println!("cargo:rerun-if-changed={p}");
            }
        }
        for path in ["Cargo.toml", "Cargo.lock", "proto", "services", "configs", "tests", "deploy", "vendor"] {
            println!("cargo:rerun-if-changed={path}");
        }
        let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
        Some(if dirty { format!("{head}-dirty") } else { head })
    });
    if let Some(commit) = commit {
        println!("cargo:rustc-env=SOCIALSTAR_BUILD_COMMIT={commit}");
    }
}
