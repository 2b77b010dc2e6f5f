//! The run directory's one owner: creating it (refusing a non-empty one, writing task.toml and
//! run.json with the run's kind tag), reading its kind back, and writing every file atomically.
//! ILG-Learn runs (`run/mod.rs`) and the baselines (`baseline/`) all go through here.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::env::config::{Demonstrator, EnvSpec};
use crate::learn::checkpoint::CheckpointError;
use crate::planner::PlanError;
use crate::spec::Task;

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// File system trouble.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// The run directory is not usable.
    #[error("{0}")]
    Dir(String),
    /// A checkpoint could not be read or written.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The planner or learner failed.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// The task cannot run here.
    #[error("{0}")]
    Task(String),
    /// The run's task.toml is not a valid task file (the diagnostics name file and line).
    #[error(transparent)]
    Spec(#[from] crate::diag::SpecErrors),
    /// The task's env, landmarks or teacher cannot be built.
    #[error(transparent)]
    World(#[from] crate::run::world::TaskError),
}

/// Wraps an I/O error with the file it concerns.
pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |cause| RunError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// What made a run directory, written as `"kind"` at the top of its run.json.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunKind {
    /// `ilg train`, or `ilg baseline rce` (ILG-Learn on the one-edge ILG).
    Ilg,
    /// `ilg baseline bc`.
    Bc,
    /// `ilg baseline hrm`.
    Hrm,
    /// `ilg baseline diffusion`.
    Diffusion,
}

impl RunKind {
    /// The kind of the run whose run.json reads `info_text`: its `kind` tag; run.json files
    /// written before the tag existed are told apart by their settings section (`bc`, `hrm`,
    /// else ILG-Learn's `planner`).
    pub fn of(info_text: &str) -> Result<RunKind, serde_json::Error> {
        #[derive(Deserialize)]
        struct Head {
            kind: Option<RunKind>,
            bc: Option<serde::de::IgnoredAny>,
            hrm: Option<serde::de::IgnoredAny>,
        }
        let head: Head = serde_json::from_str(info_text)?;
        Ok(match head {
            Head { kind: Some(k), .. } => k,
            Head { bc: Some(_), .. } => RunKind::Bc,
            Head { hrm: Some(_), .. } => RunKind::Hrm,
            _ => RunKind::Ilg,
        })
    }

    /// The kind of the run in `dir`, and its run.json text.
    pub fn read(dir: &Path) -> Result<(RunKind, String), RunError> {
        let path = dir.join("run.json");
        if !dir.is_dir() {
            return Err(RunError::Dir(format!(
                "{} is not a run directory (no such directory)",
                dir.display()
            )));
        }
        if !path.exists() {
            return Err(RunError::Dir(format!(
                "{} is not a run directory: it has no run.json (ilg writes a run directory whole, \
                 so this one was not made by a run; start one with `ilg train TASK --out DIR`)",
                dir.display()
            )));
        }
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let kind = RunKind::of(&text)
            .map_err(|e| RunError::Dir(format!("{}: not a run.json: {e}", path.display())))?;
        Ok((kind, text))
    }
}

/// What every run.json holds first, whatever made the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunHeader {
    /// ilg's version.
    pub version: String,
    /// The build that started the run ([`crate::build`]: version and git commit); empty in
    /// runs from before it was recorded.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub build: String,
    /// The command line.
    pub command: Vec<String>,
    /// The run's seed.
    pub seed: u64,
    /// The task's name.
    pub task: String,
    /// Rollouts of each evaluation during training (0: none).
    pub eval_episodes: usize,
    /// The scripted demonstrator a Stack run draws its illustrations and demonstrations from.
    /// Absent in other runs and in Stack runs from before the choice existed, which all drew
    /// from the fixed script: [`read_task`] keeps them on it when they are resumed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demonstrator: Option<Demonstrator>,
}

impl RunHeader {
    /// The header of a run this process starts on `task`: its version and command line, with
    /// the run's seed, the task's name (and Stack demonstrator) and evaluation rollouts.
    pub fn now(seed: u64, task: &Task, eval_episodes: usize) -> Self {
        RunHeader {
            version: env!("CARGO_PKG_VERSION").to_string(),
            build: crate::build(),
            command: std::env::args().collect(),
            seed,
            task: task.name.clone(),
            eval_episodes,
            demonstrator: match &task.env {
                Some(EnvSpec::RobosuiteStack(s)) => Some(s.demonstrator),
                _ => None,
            },
        }
    }
}

/// The task of the run in `dir`: its task.toml as given, with a Stack env's demonstrator the
/// one run.json records (the fixed script for a Stack run from before it was recorded, whose
/// task.toml could not name it), so a resumed run draws its remaining illustrations and
/// demonstrations as it drew the first.
pub fn read_task(dir: &Path) -> Result<Task, RunError> {
    let (_, info) = RunKind::read(dir)?;
    let header: RunHeader = serde_json::from_str(&info).map_err(|e| {
        RunError::Dir(format!(
            "{}: damaged run.json: {e}",
            dir.join("run.json").display()
        ))
    })?;
    let path = dir.join("task.toml");
    let text = crate::spec::read_task_text(&path).map_err(RunError::Dir)?;
    let mut task = Task::parse(&path, &text)?;
    if let Some(EnvSpec::RobosuiteStack(s)) = &mut task.env {
        s.demonstrator = header.demonstrator.unwrap_or(Demonstrator::Fixed);
    }
    Ok(task)
}

/// The error of a run.json whose settings fail their checks (a file a user can edit).
pub fn edited_run_json(dir: &Path, why: &impl std::fmt::Display) -> RunError {
    RunError::Dir(format!(
        "{}: settings out of range (edited or damaged?): {why}",
        dir.join("run.json").display()
    ))
}

/// The name of a run directory's lock file.
pub const LOCK_FILE: &str = ".lock";

/// Exclusive use of a run directory by this process, held while it lives (an OS file lock on
/// `DIR/.lock`, released by the OS if the process dies, so a killed run never stays locked).
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

/// The run directory this process locked last (for an error raised far from it, such as an
/// env that died, to say which run to resume).
static LAST_LOCKED: std::sync::Mutex<Option<std::path::PathBuf>> = std::sync::Mutex::new(None);

/// The run directory this process locked last, if any.
pub fn last_locked() -> Option<std::path::PathBuf> {
    LAST_LOCKED.lock().ok().and_then(|d| d.clone())
}

/// Takes the run directory `dir` for writing, or says which process has it.
pub fn lock(dir: &Path) -> Result<RunLock, RunError> {
    use std::io::{Read, Seek, Write};
    let path = dir.join(LOCK_FILE);
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(io(&path))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            // The holder writes its pid just after it locks: give it a moment to.
            let mut pid = String::new();
            for _ in 0..20 {
                pid.clear();
                file.rewind().ok();
                file.read_to_string(&mut pid).ok();
                if !pid.trim().is_empty() {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            let who = match pid.trim() {
                "" => "another ilg process".to_string(),
                p => format!("another ilg process (pid {p})"),
            };
            return Err(RunError::Dir(format!(
                "{who} is writing the run directory {}: wait for it to finish, or stop it and then `ilg resume {}`",
                dir.display(),
                dir.display()
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(&path)(e)),
    }
    file.set_len(0).map_err(io(&path))?;
    file.rewind().map_err(io(&path))?;
    write!(file, "{}", std::process::id()).map_err(io(&path))?;
    if let Ok(mut last) = LAST_LOCKED.lock() {
        *last = Some(dir.to_path_buf());
    }
    Ok(RunLock { _file: file })
}

/// Whether a process is writing a run directory, as far as this system can tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Writer {
    /// The process with this pid holds the run's lock.
    Pid(u32),
    /// No process holds it: the run is stopped or finished.
    None,
    /// This system does not say (no Linux `/proc/locks`).
    Unknown,
}

/// Which process, if any, holds `dir`'s run lock, read from the kernel's table of file locks
/// (Linux `/proc/locks`) without touching the lock: taking it, even for a moment, could make a
/// run that starts at that instant refuse its own directory.
pub fn writer(dir: &Path) -> Writer {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::fs::MetadataExt;
        let Ok(table) = std::fs::read_to_string("/proc/locks") else {
            return Writer::Unknown;
        };
        let Ok(meta) = std::fs::metadata(dir.join(LOCK_FILE)) else {
            return Writer::None;
        };
        // The kernel names a locked file as MAJOR:MINOR:INODE (major and minor in hex, at
        // least two digits); st_dev packs them as glibc's gnu_dev_major/minor unpack them.
        let dev = meta.dev();
        let major = ((dev >> 32) & 0xffff_f000) | ((dev >> 8) & 0xfff);
        let minor = ((dev >> 12) & 0xffff_ff00) | (dev & 0xff);
        let file = format!("{major:02x}:{minor:02x}:{}", meta.ino());
        lock_table_holder(&table, &file).map_or(Writer::None, Writer::Pid)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = dir;
        Writer::Unknown
    }
}

/// The pid holding a flock on `file` (MAJOR:MINOR:INODE) in a `/proc/locks` table. Lines of
/// processes waiting for a lock ("N: -> FLOCK ...") are not holders.
fn lock_table_holder(table: &str, file: &str) -> Option<u32> {
    table.lines().find_map(|line| {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f.as_slice() {
            [_, "FLOCK", _, _, pid, f, ..] if *f == file => pid.parse().ok(),
            _ => None,
        }
    })
}

/// Refuses a `dir` that exists and holds anything (a run not to be overwritten).
pub fn ensure_new(dir: &Path) -> Result<(), RunError> {
    let used = dir.exists()
        && std::fs::read_dir(dir)
            .map_err(io(dir))?
            .any(|e| e.map_or(true, |e| e.file_name() != LOCK_FILE));
    if used {
        return Err(RunError::Dir(format!(
            "run directory {} already exists and is not empty: continue it with `ilg resume {}` \
             or choose another --out",
            dir.display(),
            dir.display()
        )));
    }
    Ok(())
}

/// Makes the run directory `dir` (and its `subdirs`), locked for this process: task.toml holds
/// `task_text`, run.json the kind tag followed by `info`. The directory is made whole under a
/// temporary name next to it and renamed into place, so a process killed while making it leaves
/// no half-made run (only a hidden `.NAME.making-PID` that the next creation clears). Two
/// processes creating the same directory at once: one gets it, the other a clear error.
pub fn create(
    dir: &Path,
    kind: RunKind,
    task_text: &str,
    info: &impl Serialize,
    subdirs: &[&str],
) -> Result<RunLock, RunError> {
    create_with_files(dir, kind, task_text, info, subdirs, &[])
}

/// [`create`], with copies of `files` (name inside the run directory, source path) made with
/// it: the files a run reads again on resume (a task's illustrations files), so that the run
/// does not depend on where its task file was.
pub fn create_with_files(
    dir: &Path,
    kind: RunKind,
    task_text: &str,
    info: &impl Serialize,
    subdirs: &[&str],
    files: &[(String, std::path::PathBuf)],
) -> Result<RunLock, RunError> {
    ensure_new(dir)?;
    let name = dir
        .file_name()
        .ok_or_else(|| RunError::Dir(format!("{} cannot be a run directory", dir.display())))?
        .to_string_lossy()
        .into_owned();
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(io(&parent))?;
    clear_abandoned(&parent, &name);
    let making = parent.join(format!(".{name}.making-{}", std::process::id()));
    std::fs::remove_dir_all(&making).ok();
    std::fs::create_dir(&making).map_err(io(&making))?;
    let held = lock(&making)?;
    for s in subdirs {
        std::fs::create_dir_all(making.join(s)).map_err(io(&making))?;
    }
    write_atomic(&making.join("task.toml"), task_text.as_bytes())?;
    for (name, src) in files {
        let to = making.join(name);
        if let Some(p) = to.parent() {
            std::fs::create_dir_all(p).map_err(io(p))?;
        }
        if let Err(e) = std::fs::copy(src, &to) {
            std::fs::remove_dir_all(&making).ok();
            return Err(RunError::Dir(format!(
                "cannot copy {} into the run: {e}",
                src.display()
            )));
        }
    }
    #[derive(Serialize)]
    struct Tagged<'a, T> {
        kind: RunKind,
        #[serde(flatten)]
        info: &'a T,
    }
    let json = serde_json::to_vec_pretty(&Tagged { kind, info })
        .expect("invariant: plain data serialises");
    write_atomic(&making.join("run.json"), &json)?;
    // An empty directory (or one holding only a lock nobody holds, left by an older ilg) is
    // replaced; a directory another process filled meanwhile makes the rename fail.
    if dir.join(LOCK_FILE).exists() {
        let _stale = lock(dir)?;
        std::fs::remove_file(dir.join(LOCK_FILE)).ok();
    }
    if let Err(e) = std::fs::rename(&making, dir) {
        std::fs::remove_dir_all(&making).ok();
        return Err(match e.kind() {
            std::io::ErrorKind::DirectoryNotEmpty | std::io::ErrorKind::AlreadyExists => {
                ensure_new(dir).err().unwrap_or_else(|| io(dir)(e))
            }
            _ => io(dir)(e),
        });
    }
    if let Ok(mut last) = LAST_LOCKED.lock() {
        *last = Some(dir.to_path_buf());
    }
    Ok(held)
}

/// Removes `.NAME.making-*` directories in `parent` that no live process holds (left by a
/// creation that was killed).
fn clear_abandoned(parent: &Path, name: &str) {
    let prefix = format!(".{name}.making-");
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let path = e.path();
            if let Ok(held) = lock(&path) {
                drop(held);
                std::fs::remove_dir_all(&path).ok();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kind_is_the_tag_or_for_old_run_json_the_settings_section() {
        let of = |t: &str| RunKind::of(t).unwrap();
        assert_eq!(of(r#"{"kind": "hrm", "seed": 0}"#), RunKind::Hrm);
        assert_eq!(of(r#"{"kind": "ilg", "bc": 1}"#), RunKind::Ilg);
        // run.json files from before the tag.
        assert_eq!(of(r#"{"seed": 0, "bc": {"demos": 100}}"#), RunKind::Bc);
        assert_eq!(of(r#"{"seed": 0, "hrm": {"hidden": 256}}"#), RunKind::Hrm);
        assert_eq!(of(r#"{"seed": 0, "planner": {}}"#), RunKind::Ilg);
        assert!(RunKind::of(r#"{"kind": "dqn"}"#).is_err());
        assert!(RunKind::of("not json").is_err());
    }

    #[test]
    fn the_writer_is_the_process_holding_the_lock_and_reading_it_takes_nothing() {
        let dir = std::env::temp_dir().join(format!("ilg-writer-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(writer(&dir), Writer::None, "no lock file yet");
        let held = lock(&dir).unwrap();
        if cfg!(target_os = "linux") {
            assert_eq!(writer(&dir), Writer::Pid(std::process::id()));
        } else {
            assert_eq!(writer(&dir), Writer::Unknown);
        }
        drop(held);
        // Asking did not take the lock: it can be taken again, and nobody holds it now.
        let again = lock(&dir).unwrap();
        drop(again);
        if cfg!(target_os = "linux") {
            assert_eq!(writer(&dir), Writer::None);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_process_waiting_for_a_lock_is_not_its_holder() {
        let table = "1: FLOCK  ADVISORY  WRITE 5931 fe:00:5310116 0 EOF\n\
                     2: -> FLOCK  ADVISORY  WRITE 77 fe:00:42 0 EOF\n\
                     3: POSIX  ADVISORY  WRITE 88 fe:00:43 0 EOF\n\
                     4: FLOCK  ADVISORY  WRITE 12 fe:00:42 0 EOF\n";
        assert_eq!(lock_table_holder(table, "fe:00:42"), Some(12));
        assert_eq!(lock_table_holder(table, "fe:00:5310116"), Some(5931));
        assert_eq!(
            lock_table_holder(table, "fe:00:43"),
            None,
            "POSIX locks are not ilg's"
        );
        assert_eq!(lock_table_holder(table, "fe:01:42"), None, "another device");
        assert_eq!(lock_table_holder("", "fe:00:42"), None);
    }

    #[test]
    fn create_tags_run_json_and_refuses_a_used_directory() {
        let dir = std::env::temp_dir().join(format!("ilg-dir-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        #[derive(Serialize)]
        struct Info {
            seed: u64,
        }
        create(
            &dir,
            RunKind::Bc,
            "name = \"x\"",
            &Info { seed: 3 },
            &["checkpoints"],
        )
        .unwrap();
        let (kind, text) = RunKind::read(&dir).unwrap();
        assert_eq!(kind, RunKind::Bc);
        assert!(
            text.trim_start()
                .starts_with("{\n  \"kind\": \"bc\",\n  \"seed\": 3"),
            "{text}"
        );
        assert!(dir.join("checkpoints").is_dir());
        let e = create(&dir, RunKind::Bc, "", &Info { seed: 3 }, &[]).unwrap_err();
        assert!(
            e.to_string().contains("already exists and is not empty"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_stack_run_keeps_the_demonstrator_it_started_with() {
        let dir = std::env::temp_dir().join(format!("ilg-demonstrator-{}", std::process::id()));
        let (path, text) = Task::resolve_text("stack-ab").unwrap();
        let task = Task::parse(&path, &text).unwrap();
        let stack = |t: &Task| match &t.env {
            Some(EnvSpec::RobosuiteStack(s)) => s.demonstrator,
            other => panic!("not a Stack env: {other:?}"),
        };
        assert_eq!(stack(&task), Demonstrator::Varied);
        let header = RunHeader::now(3, &task, 0);
        assert_eq!(header.demonstrator, Some(Demonstrator::Varied));
        let mut old = serde_json::to_value(&header).unwrap();
        old.as_object_mut().unwrap().remove("demonstrator");
        let fixed = text.replace("demonstrator = \"varied\"", "demonstrator = \"fixed\"");
        let fixed_header = RunHeader::now(3, &Task::parse(&path, &fixed).unwrap(), 0);
        assert_eq!(fixed_header.demonstrator, Some(Demonstrator::Fixed));
        for (info, task_text, want) in [
            (
                serde_json::to_value(&header).unwrap(),
                text.as_str(),
                Demonstrator::Varied,
            ),
            (
                serde_json::to_value(&fixed_header).unwrap(),
                &fixed,
                Demonstrator::Fixed,
            ),
            // A Stack run from before the choice: its task.toml (as given) cannot name it.
            (old, text.as_str(), Demonstrator::Fixed),
        ] {
            std::fs::remove_dir_all(&dir).ok();
            create(&dir, RunKind::Ilg, task_text, &info, &[]).unwrap();
            assert_eq!(stack(&read_task(&dir).unwrap()), want, "{info}");
        }
        // Other runs record none.
        let (path, text) = Task::resolve_text("diagonal-maze-3x3").unwrap();
        let maze = Task::parse(&path, &text).unwrap();
        assert_eq!(RunHeader::now(3, &maze, 0).demonstrator, None);
        assert!(
            !serde_json::to_string(&RunHeader::now(3, &maze, 0))
                .unwrap()
                .contains("demonstrator")
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_locked_run_directory_refuses_a_second_writer_and_frees_on_drop() {
        let dir = std::env::temp_dir().join(format!("ilg-lock-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        let held = lock(&dir).unwrap();
        let e = lock(&dir).unwrap_err().to_string();
        assert!(
            e.contains(&format!("pid {}", std::process::id())) && e.contains("ilg resume"),
            "{e}"
        );
        drop(held);
        lock(&dir).unwrap();
        // The lock file alone does not make a directory used.
        ensure_new(&dir).unwrap();
        std::fs::remove_dir_all(&dir).ok();
    }
}
