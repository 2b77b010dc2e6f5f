//! Child processes, a few at a time: what `--seeds` and `ilg sweep --backend local` share.

use std::process::{Child, Command, Output, Stdio};

use anyhow::{Context, Result};

/// Runs each `(tag, command)` as a child process with its stdout piped, at most `jobs` at once,
/// in order; `started` is called as each starts, `done` with its tag and output as each ends
/// (in the order they end). A child must print little, or its pipe fills while it waits here.
pub(crate) fn run_children<T>(
    jobs: usize,
    commands: impl IntoIterator<Item = (T, Command)>,
    mut started: impl FnMut(&T),
    mut done: impl FnMut(T, Output) -> Result<()>,
) -> Result<()> {
    let mut pending = commands.into_iter();
    let mut running: Vec<(T, Child)> = Vec::new();
    loop {
        while running.len() < jobs.max(1) {
            let Some((tag, mut cmd)) = pending.next() else {
                break;
            };
            let child = cmd
                .stdout(Stdio::piped())
                .spawn()
                .with_context(|| format!("starting {:?}", cmd.get_program()))?;
            started(&tag);
            running.push((tag, child));
        }
        if running.is_empty() {
            return Ok(());
        }
        let finished = loop {
            let mut found = None;
            for (k, (_, child)) in running.iter_mut().enumerate() {
                if child
                    .try_wait()
                    .context("polling a child process")?
                    .is_some()
                {
                    found = Some(k);
                    break;
                }
            }
            match found {
                Some(k) => break k,
                None => std::thread::sleep(std::time::Duration::from_millis(100)),
            }
        };
        let (tag, child) = running.remove(finished);
        let out = child
            .wait_with_output()
            .context("collecting a child process")?;
        done(tag, out)?;
    }
}
