//! Records which code the binary is built from (git commit and whether the tree was dirty) for the
//! provenance of every run result. Without git (a source tarball), both are left empty.
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    for path in ["src", "../consistency-core/src", "../Cargo.lock"] {
        println!("cargo:rerun-if-changed={path}");
    }
    // Git's own files, where git says they are: in a worktree `.git` is a file and HEAD, the
    // index and the branch's ref live elsewhere (a path that does not exist would make cargo
    // rerun this script, and rebuild the harness, on every invocation).
    let mut watched = vec![
        git(&["rev-parse", "--git-path", "HEAD"]),
        git(&["rev-parse", "--git-path", "index"]),
    ];
    if let Some(head_ref) = git(&["symbolic-ref", "-q", "HEAD"]) {
        watched.push(git(&["rev-parse", "--git-path", &head_ref]));
    }
    for path in watched.into_iter().flatten() {
        if std::path::Path::new(&path).exists() {
            println!("cargo:rerun-if-changed={path}");
        }
    }
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_default();
    let dirty = match git(&["status", "--porcelain", "--untracked-files=no"]) {
        Some(s) => (!s.is_empty()).to_string(),
        None => String::new(),
    };
    println!("cargo:rustc-env=CONSISTENCY_IL_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=CONSISTENCY_IL_GIT_DIRTY={dirty}");
}
