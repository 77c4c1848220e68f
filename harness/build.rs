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
    for path in [
        "../.git/HEAD",
        "../.git/index",
        "src",
        "../consistency-core/src",
        "../Cargo.lock",
    ] {
        println!("cargo:rerun-if-changed={path}");
    }
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_default();
    let dirty = match git(&["status", "--porcelain", "--untracked-files=no"]) {
        Some(s) => (!s.is_empty()).to_string(),
        None => String::new(),
    };
    println!("cargo:rustc-env=CONSISTENCY_IL_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=CONSISTENCY_IL_GIT_DIRTY={dirty}");
}
