//! A teacher outside the process: a person in a browser, or a script, answering through a
//! queue ([`Desk`]) that an HTTP server (the `ilg` command's `--teacher browser`) exposes as a
//! JSON API; and a replay of recorded answers (`--teacher replay:FILE`).
//!
//! Every answer is appended to an answer book (`RUN/answers.jsonl`, one JSON object per line,
//! flushed before the run goes on) under the request's signature: an illustration's (vertex,
//! path, count), a query's vertex and a hash of its rollout. A request whose signature the book
//! holds is answered from it, so a resumed run (which re-runs the interval after its last
//! checkpoint, with the same rollouts) never asks a person twice, and a run can be re-done from
//! a book alone.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex};

use serde::{Deserialize, Serialize};

use super::{Rollout, Teacher, TeacherError, Verdict};
use crate::graph::VertexId;

/// What the teacher is asked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Ask {
    /// requestIllustration: `count` observations of landmark `vertex` after `path`.
    Illustration {
        /// The landmark's name.
        vertex: String,
        /// The path's vertex names.
        path: Vec<String>,
        /// How many observations.
        count: usize,
    },
    /// querySuccess: did `observations` (a rollout, step 0 first) reach landmark `vertex`?
    Query {
        /// The landmark's name.
        vertex: String,
        /// The rollout.
        observations: Vec<Vec<f64>>,
    },
}

/// A request waiting for its answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pending {
    /// Its id (answers name it).
    pub id: u64,
    /// What is asked.
    #[serde(flatten)]
    pub ask: Ask,
}

/// An answer, as posted: `{"id", "success", "entry_step"}` or `{"id", "observations"}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Answer {
    /// The request's id.
    pub id: u64,
    /// A query's answer.
    #[serde(default)]
    pub success: Option<bool>,
    /// For a "yes": the first step the landmark was reached (default: the last step).
    #[serde(default)]
    pub entry_step: Option<usize>,
    /// An illustration's observations.
    #[serde(default)]
    pub observations: Option<Vec<Vec<f64>>>,
}

/// What the run knows about itself, for the page's header.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// The task's name.
    pub task: String,
    /// The vertices' names.
    pub vertices: Vec<String>,
    /// The edges, as (from, to) indices.
    pub edges: Vec<(usize, usize)>,
    /// Questions answered so far (queries and illustrations).
    pub answered: u64,
    /// Of those, answered from the answer book without asking.
    pub from_book: u64,
    /// A one-line note the run posts (edge in training, estimates).
    pub note: String,
    /// Numbers per observation.
    pub obs_dim: usize,
    /// For point mazes: the plane to draw rollouts on and to click illustrations in.
    pub plane: Option<Plane>,
}

/// A point maze's plane, in metres: observations are (x, y, vx, vy).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// (x min, y min, x max, y max) of the whole maze.
    pub bounds: [f64; 4],
    /// Wall cells as (x min, y min, x max, y max).
    pub walls: Vec<[f64; 4]>,
    /// Landmark disks: (vertex name, centre, radius).
    pub disks: Vec<(String, [f64; 2], f64)>,
}

#[derive(Default)]
struct DeskState {
    next_id: u64,
    pending: Option<Pending>,
    answer: Option<Answer>,
    status: Status,
}

/// The queue between the run (which asks and waits) and a server (which shows and answers).
#[derive(Default)]
pub struct Desk {
    state: Mutex<DeskState>,
    changed: Condvar,
}

/// Why an answer was refused (the server answers 400 with it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct BadAnswer(pub String);

impl Desk {
    /// A new desk for `status` (the task and its ILG).
    pub fn new(status: Status) -> Arc<Desk> {
        Arc::new(Desk {
            state: Mutex::new(DeskState {
                status,
                ..DeskState::default()
            }),
            changed: Condvar::new(),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, DeskState> {
        // A panic elsewhere while holding the lock leaves plain data: keep serving it.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The waiting requests (at most one: the run asks one question at a time).
    pub fn pending(&self) -> Vec<Pending> {
        self.lock().pending.iter().cloned().collect()
    }

    /// The run's status.
    pub fn status(&self) -> Status {
        self.lock().status.clone()
    }

    /// Sets the status note.
    pub fn note(&self, note: String) {
        self.lock().status.note = note;
    }

    /// Delivers an answer, checked against its request (`obs_dim`: the observation size).
    pub fn answer(&self, a: Answer, obs_dim: usize) -> Result<(), BadAnswer> {
        let mut s = self.lock();
        let Some(p) = &s.pending else {
            return Err(BadAnswer(format!(
                "no request is waiting (answer for id {})",
                a.id
            )));
        };
        if p.id != a.id {
            return Err(BadAnswer(format!(
                "request {} is waiting, not {}",
                p.id, a.id
            )));
        }
        check(&p.ask, &a, obs_dim)?;
        s.answer = Some(a);
        s.pending = None;
        self.changed.notify_all();
        Ok(())
    }

    /// Posts `ask` and waits for its answer.
    fn ask(&self, ask: Ask) -> Answer {
        let mut s = self.lock();
        let id = s.next_id;
        s.next_id += 1;
        s.pending = Some(Pending { id, ask });
        s.answer = None;
        self.changed.notify_all();
        loop {
            if let Some(a) = s.answer.take_if(|a| a.id == id) {
                s.status.answered += 1;
                return a;
            }
            s = self.changed.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }
}

/// Is `a` a well-formed answer to `ask`?
fn check(ask: &Ask, a: &Answer, obs_dim: usize) -> Result<(), BadAnswer> {
    match ask {
        Ask::Query { observations, .. } => {
            let Some(success) = a.success else {
                return Err(BadAnswer(
                    "a query's answer needs `success` (true or false)".into(),
                ));
            };
            if a.observations.is_some() {
                return Err(BadAnswer("a query's answer has no `observations`".into()));
            }
            if let Some(e) = a.entry_step {
                if !success {
                    return Err(BadAnswer("`entry_step` is for a \"yes\" only".into()));
                }
                if e >= observations.len() {
                    return Err(BadAnswer(format!(
                        "entry_step {e} is past the rollout's last step {}",
                        observations.len().saturating_sub(1)
                    )));
                }
            }
            Ok(())
        }
        Ask::Illustration { count, .. } => {
            let Some(obs) = &a.observations else {
                return Err(BadAnswer(
                    "an illustration's answer needs `observations`".into(),
                ));
            };
            if a.success.is_some() || a.entry_step.is_some() {
                return Err(BadAnswer(
                    "an illustration's answer has only `observations`".into(),
                ));
            }
            if obs.len() != *count {
                return Err(BadAnswer(format!(
                    "{} observations asked, {} given",
                    count,
                    obs.len()
                )));
            }
            for (i, o) in obs.iter().enumerate() {
                if o.len() != obs_dim {
                    return Err(BadAnswer(format!(
                        "observation {i} has {} numbers, the env's have {obs_dim}",
                        o.len()
                    )));
                }
                if let Some(j) = o.iter().position(|x| !x.is_finite()) {
                    return Err(BadAnswer(format!(
                        "observation {i}, number {j} is not finite"
                    )));
                }
            }
            Ok(())
        }
    }
}

/// A request's key in the answer book.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Key {
    Illustration {
        vertex: String,
        path: Vec<String>,
        count: usize,
    },
    Query {
        vertex: String,
        /// FNV-1a over the rollout's length and the bits of its observations.
        rollout: String,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Entry {
    #[serde(flatten)]
    key: Key,
    #[serde(default)]
    success: Option<bool>,
    #[serde(default)]
    entry_step: Option<usize>,
    #[serde(default)]
    observations: Option<Vec<Vec<f64>>>,
}

fn rollout_hash(r: &Rollout) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(r.dim as u64);
    eat(r.len() as u64);
    for x in &r.obs {
        eat(x.to_bits());
    }
    format!("{h:016x}")
}

/// Where a remote teacher's answers come from.
pub enum Source {
    /// A person or script through the desk (recording into the book).
    Desk(Arc<Desk>),
    /// Only the book (`--teacher replay:FILE`): a request it does not hold is an error.
    Replay,
}

/// A teacher answering through a [`Desk`] or from an answer book.
pub struct RemoteTeacher {
    names: Vec<String>,
    obs_dim: usize,
    source: Source,
    book: HashMap<Key, Entry>,
    /// Where new answers are appended (None for a replay).
    record: Option<PathBuf>,
    book_path: PathBuf,
}

impl RemoteTeacher {
    /// A teacher for an ILG with vertex `names` and observations of `obs_dim` numbers,
    /// answering from the book at `book` (if it exists) and else from `source`; a desk's
    /// answers are appended to `book`.
    pub fn new(
        names: Vec<String>,
        obs_dim: usize,
        source: Source,
        book: &Path,
    ) -> Result<Self, TeacherError> {
        let mut entries = HashMap::new();
        if book.exists() {
            let text = std::fs::read_to_string(book).map_err(|e| {
                TeacherError::Unavailable(format!("reading {}: {e}", book.display()))
            })?;
            for (i, line) in text.lines().enumerate() {
                if line.trim().is_empty() {
                    continue;
                }
                match serde_json::from_str::<Entry>(line) {
                    Ok(e) => {
                        entries.insert(e.key.clone(), e);
                    }
                    // A line cut short by a kill is the last one: what it held is asked again.
                    Err(_) if i + 1 == text.lines().count() => {}
                    Err(e) => {
                        return Err(TeacherError::Unavailable(format!(
                            "{}:{}: not an answer: {e}",
                            book.display(),
                            i + 1
                        )));
                    }
                }
            }
        } else if matches!(source, Source::Replay) {
            return Err(TeacherError::Unavailable(format!(
                "no answer book {}",
                book.display()
            )));
        }
        let record = matches!(source, Source::Desk(_)).then(|| book.to_path_buf());
        // A last line cut short by a kill held no complete answer: drop it before appending,
        // so that the next answer starts a line of its own.
        if record.is_some() && book.exists() {
            let text = std::fs::read(book).map_err(|e| {
                TeacherError::Unavailable(format!("reading {}: {e}", book.display()))
            })?;
            if !text.is_empty() && !text.ends_with(b"\n") {
                let keep = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                std::fs::OpenOptions::new()
                    .write(true)
                    .open(book)
                    .and_then(|f| f.set_len(keep as u64))
                    .map_err(|e| {
                        TeacherError::Unavailable(format!("repairing {}: {e}", book.display()))
                    })?;
            }
        }
        Ok(RemoteTeacher {
            names,
            obs_dim,
            source,
            book: entries,
            record,
            book_path: book.to_path_buf(),
        })
    }

    fn name(&self, v: VertexId) -> String {
        self.names
            .get(v)
            .cloned()
            .unwrap_or_else(|| format!("#{v}"))
    }

    fn answer(&mut self, key: Key, ask: Ask) -> Result<Entry, TeacherError> {
        if let Some(e) = self.book.get(&key) {
            if let Source::Desk(d) = &self.source {
                d.lock().status.from_book += 1;
            }
            return Ok(e.clone());
        }
        let desk = match &self.source {
            Source::Desk(d) => d.clone(),
            Source::Replay => {
                return Err(TeacherError::Unavailable(format!(
                    "the answer book {} holds no answer to {}",
                    self.book_path.display(),
                    match &key {
                        Key::Illustration {
                            vertex,
                            path,
                            count,
                        } => format!(
                            "an illustration of {count} observations of \"{vertex}\" after {}",
                            path.join(" -> ")
                        ),
                        Key::Query { vertex, rollout } =>
                            format!("a query of \"{vertex}\" on rollout {rollout}"),
                    }
                )));
            }
        };
        let a = desk.ask(ask);
        let e = Entry {
            key: key.clone(),
            success: a.success,
            entry_step: a.entry_step,
            observations: a.observations,
        };
        if let Some(path) = &self.record {
            let line = serde_json::to_string(&e).expect("invariant: plain data serialises");
            let fail = |err: std::io::Error| {
                TeacherError::Unavailable(format!("recording to {}: {err}", path.display()))
            };
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)
                .map_err(fail)?;
            writeln!(f, "{line}").map_err(fail)?;
            f.sync_data().map_err(fail)?;
        }
        self.book.insert(key, e.clone());
        Ok(e)
    }
}

impl Teacher for RemoteTeacher {
    fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        let vertex = self.name(v);
        let path: Vec<String> = path.iter().map(|&p| self.name(p)).collect();
        let key = Key::Illustration {
            vertex: vertex.clone(),
            path: path.clone(),
            count,
        };
        let e = self.answer(
            key,
            Ask::Illustration {
                vertex,
                path,
                count,
            },
        )?;
        let obs = e.observations.unwrap_or_default();
        let ok = obs.len() == count && obs.iter().all(|o| o.len() == self.obs_dim);
        if !ok {
            return Err(TeacherError::Unavailable(format!(
                "{}: a recorded illustration does not fit ({} observations of {} numbers asked)",
                self.book_path.display(),
                count,
                self.obs_dim
            )));
        }
        Ok(obs)
    }

    fn query_success(&mut self, v: VertexId, rollout: &Rollout) -> Result<Verdict, TeacherError> {
        let vertex = self.name(v);
        let key = Key::Query {
            vertex: vertex.clone(),
            rollout: rollout_hash(rollout),
        };
        let observations = (0..rollout.len()).map(|t| rollout.at(t).to_vec()).collect();
        let e = self.answer(
            key,
            Ask::Query {
                vertex,
                observations,
            },
        )?;
        let success = e.success.unwrap_or(false);
        Ok(Verdict {
            success,
            entry_step: success.then(|| e.entry_step.unwrap_or(rollout.len().saturating_sub(1))),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rollout(n: usize) -> Rollout {
        let mut r = Rollout::new(2);
        for t in 0..n {
            r.push(&[t as f64, 1.0]);
        }
        r
    }

    #[test]
    fn answers_go_through_the_desk_are_checked_recorded_and_replayed() {
        let dir = std::env::temp_dir().join(format!("ilg-remote-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let book = dir.join("answers.jsonl");
        std::fs::remove_file(&book).ok();
        let desk = Desk::new(Status::default());
        let names = vec!["S".to_string(), "G".to_string()];
        let mut t =
            RemoteTeacher::new(names.clone(), 2, Source::Desk(desk.clone()), &book).unwrap();
        // A "person" on another thread.
        let d = desk.clone();
        let person = std::thread::spawn(move || {
            let mut answered = 0;
            while answered < 2 {
                let Some(p) = d.pending().pop() else {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                    continue;
                };
                let bad = |a: Answer| d.answer(a, 2).unwrap_err().0;
                match &p.ask {
                    Ask::Illustration { count, .. } => {
                        assert!(
                            bad(Answer {
                                id: p.id + 1,
                                success: None,
                                entry_step: None,
                                observations: Some(vec![vec![0.0, 0.0]; *count])
                            })
                            .contains("not")
                        );
                        assert!(
                            bad(Answer {
                                id: p.id,
                                success: None,
                                entry_step: None,
                                observations: Some(vec![vec![0.0]; *count])
                            })
                            .contains("numbers")
                        );
                        assert!(
                            bad(Answer {
                                id: p.id,
                                success: None,
                                entry_step: None,
                                observations: Some(vec![vec![f64::NAN, 0.0]; *count])
                            })
                            .contains("finite")
                        );
                        d.answer(
                            Answer {
                                id: p.id,
                                success: None,
                                entry_step: None,
                                observations: Some(vec![vec![4.0, 5.0]; *count]),
                            },
                            2,
                        )
                        .unwrap();
                    }
                    Ask::Query { observations, .. } => {
                        assert_eq!(observations.len(), 5);
                        assert!(
                            bad(Answer {
                                id: p.id,
                                success: Some(true),
                                entry_step: Some(9),
                                observations: None
                            })
                            .contains("past")
                        );
                        d.answer(
                            Answer {
                                id: p.id,
                                success: Some(true),
                                entry_step: Some(3),
                                observations: None,
                            },
                            2,
                        )
                        .unwrap();
                    }
                }
                answered += 1;
            }
        });
        let obs = t.request_illustration(1, &[0], 3).unwrap();
        assert_eq!(obs, vec![vec![4.0, 5.0]; 3]);
        let v = t.query_success(1, &rollout(5)).unwrap();
        assert_eq!(
            v,
            Verdict {
                success: true,
                entry_step: Some(3)
            }
        );
        person.join().unwrap();
        // The same questions again (a resumed interval): from the book, nobody asked.
        assert_eq!(t.query_success(1, &rollout(5)).unwrap().entry_step, Some(3));
        // A kill in the middle of writing an answer leaves half a line: the next teacher of
        // the run drops it and records on a line of its own.
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&book)
            .unwrap();
        std::io::Write::write_all(&mut f, b"{\"kind\":\"query\",\"ver").unwrap();
        drop(f);
        let t2 = RemoteTeacher::new(
            vec!["S".into(), "G".into()],
            2,
            Source::Desk(desk.clone()),
            &book,
        )
        .unwrap();
        drop(t2);
        assert!(std::fs::read_to_string(&book).unwrap().ends_with("}\n"));
        // A replay answers from the book alone, and says what it lacks.
        let mut r = RemoteTeacher::new(names, 2, Source::Replay, &book).unwrap();
        assert_eq!(
            r.request_illustration(1, &[0], 3).unwrap()[0],
            vec![4.0, 5.0]
        );
        assert!(r.query_success(1, &rollout(5)).unwrap().success);
        let e = r.query_success(1, &rollout(6)).unwrap_err().to_string();
        assert!(e.contains("holds no answer") && e.contains("\"G\""), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
