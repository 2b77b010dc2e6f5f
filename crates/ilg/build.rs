// Two things baked in at build time:
// - the git commit the source was built from (`ILG_GIT_COMMIT`, with " (modified)" when
//   tracked files other than the documentation differ from it), so a run's run.json can say
//   which build started it and which builds resumed it; absent outside a git checkout;
// - with the `stack` feature, where `scripts/setup-stack` put MuJoCo: the link directory as an
//   rpath and as `ILG_STACK_LIB_DIR`, so the built program needs no environment variables at
//   run time.

use std::path::Path;
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    // The commit is read by `ilg::build()`, in the library only; ilg-cli includes this script
    // for the MuJoCo part.
    if std::env::var("CARGO_PKG_NAME").as_deref() == Ok("ilg") {
        git_commit();
    }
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

/// `git` in the crate's directory: its trimmed output, or None (no git, not a checkout).
fn git(args: &[&str]) -> Option<String> {
    // `--no-optional-locks`: `git status` would otherwise refresh and rewrite the index, which
    // this script watches, so every build would run it again.
    let out = Command::new("git")
        .arg("--no-optional-locks")
        .args(args)
        .current_dir(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets it"))
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Sets `ILG_GIT_COMMIT`, and asks cargo to run this again when the commit or the sources change
/// (a commit moves HEAD or its branch and rewrites the index; an edit touches `src` or one of
/// the workspace's files below).
fn git_commit() {
    println!("cargo:rerun-if-changed=src");
    println!("cargo:rerun-if-changed=Cargo.toml");
    let Some(commit) = git(&["rev-parse", "--short=12", "HEAD"]) else {
        return;
    };
    // Files outside the crate that go into the build: the built-in tasks, the Python side of
    // the bridges, the workspace's manifest and lock; the tracked ones only (a watched
    // directory would be rescanned, Python's caches included).
    let top = git(&["rev-parse", "--show-toplevel"]);
    let files = git(&[
        "ls-files",
        "--full-name",
        "--",
        ":(top)tasks",
        ":(top)python",
    ]);
    if let (Some(top), Some(files)) = (top, files) {
        let rest = ["Cargo.toml", "Cargo.lock"];
        for f in files.lines().chain(rest) {
            let p = Path::new(&top).join(f);
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        let dir = Path::new(&dir);
        let mut watch = vec![dir.join("HEAD"), dir.join("index"), dir.join("packed-refs")];
        if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
            watch.push(dir.join(branch));
        }
        // Only existing files: cargo would run a script watching a missing one every build.
        for p in watch.iter().filter(|p| p.exists()) {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    // Tracked files other than the documentation that differ from the commit.
    let modified = git(&[
        "status",
        "--porcelain",
        "--untracked-files=no",
        "--",
        ":(top)",
        ":(top,exclude)docs",
        ":(top,exclude)*.md",
    ])
    .is_some_and(|s| !s.is_empty());
    let suffix = if modified { " (modified)" } else { "" };
    println!("cargo:rustc-env=ILG_GIT_COMMIT={commit}{suffix}");
}
