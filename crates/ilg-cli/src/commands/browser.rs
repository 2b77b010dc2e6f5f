//! `--teacher browser`: the teacher's page and its JSON API on loopback, and
//! `--teacher replay:FILE`. The queue itself is `ilg::teacher::remote::Desk`.
//!
//! Routes (every request needs the run's token: `?token=TOKEN` or `Authorization: Bearer
//! TOKEN`, else 401):
//! - `GET /` the page;
//! - `GET /api/status` the task, its ILG, the plane of a maze, questions answered so far;
//! - `GET /api/pending` the waiting requests (`[{"id", "kind", "vertex", "path", "count"}]` or
//!   `[{"id", "kind": "query", "vertex", "observations"}]`);
//! - `POST /api/answer` `{"id", "success", "entry_step"}` or `{"id", "observations"}`: 200, or
//!   400 with what is wrong.

use std::io::Read;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use ilg::run::Run;
use ilg::teacher::remote::{Answer, Desk, Source};
use tiny_http::{Header, Method, Request, Response, Server};

/// The page, shipped inside the binary.
const PAGE: &str = include_str!("teacher.html");

/// The largest answer body accepted (an illustration of many long observations).
const MAX_BODY: u64 = 64 << 20;

/// Who answers a run's questions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TeacherChoice {
    /// The task file's landmark rule.
    Simulated,
    /// A person or script through the page and API.
    Browser,
    /// Only a recorded answer book.
    Replay(PathBuf),
}

impl TeacherChoice {
    /// `simulated`, `browser` or `replay:FILE`.
    pub fn parse(s: &str) -> Result<TeacherChoice> {
        match s {
            "simulated" => Ok(TeacherChoice::Simulated),
            "browser" => Ok(TeacherChoice::Browser),
            _ => match s.strip_prefix("replay:") {
                // Absolute, so that run.json names it wherever the run is resumed from.
                Some(f) if !f.is_empty() => Ok(TeacherChoice::Replay(
                    std::fs::canonicalize(f)
                        .with_context(|| format!("--teacher replay:{f}: no answer book there"))?,
                )),
                _ => anyhow::bail!(
                    "--teacher {s}: use simulated, browser or replay:FILE (a run's answers.jsonl)"
                ),
            },
        }
    }

    /// What run.json records.
    pub fn name(&self) -> String {
        match self {
            TeacherChoice::Simulated => "simulated".into(),
            TeacherChoice::Browser => "browser".into(),
            TeacherChoice::Replay(f) => format!("replay:{}", f.display()),
        }
    }
}

/// Puts `run`'s questions to `choice`: for `browser`, starts the server on `listen` (loopback
/// only; port 0 = any free port) and prints the page's address on its own line.
pub fn attach(run: &mut Run, choice: &TeacherChoice, listen: &str) -> Result<Option<Arc<Desk>>> {
    match choice {
        TeacherChoice::Simulated => Ok(None),
        TeacherChoice::Replay(book) => {
            run.use_remote_teacher(Source::Replay, Some(book))?;
            Ok(None)
        }
        TeacherChoice::Browser => {
            let desk = Desk::new(run.remote_status());
            run.use_remote_teacher(Source::Desk(desk.clone()), None)?;
            let addr: SocketAddr = listen
                .parse()
                .with_context(|| format!("--listen {listen}: expected IP:PORT"))?;
            anyhow::ensure!(
                addr.ip().is_loopback(),
                "--listen {listen}: the teacher's page is served on loopback only (127.0.0.1 or \
                 ::1); reach it from elsewhere through an SSH tunnel"
            );
            let server = Server::http(addr)
                .map_err(|e| anyhow::anyhow!("--listen {listen}: cannot listen: {e}"))?;
            let port = server
                .server_addr()
                .to_ip()
                .map_or(addr.port(), |a| a.port());
            let token = token()?;
            let obs_dim = desk.status().obs_dim;
            let d = desk.clone();
            let t = token.clone();
            std::thread::spawn(move || serve(server, d, t, obs_dim));
            let host = if addr.is_ipv6() {
                format!("[{}]", addr.ip())
            } else {
                addr.ip().to_string()
            };
            println!("teacher: open http://{host}:{port}/?token={token}");
            use std::io::Write;
            std::io::stdout().flush().ok();
            Ok(Some(desk))
        }
    }
}

/// 128 random bits from the OS, as hex.
fn token() -> Result<String> {
    let mut b = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut b))
        .context("reading /dev/urandom for the page's token")?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

fn serve(server: Server, desk: Arc<Desk>, token: String, obs_dim: usize) {
    for req in server.incoming_requests() {
        let _ = handle(req, &desk, &token, obs_dim);
    }
}

fn json_header() -> Header {
    Header::from_bytes("Content-Type", "application/json").expect("invariant: valid header")
}

fn reply(req: Request, code: u16, body: String, json: bool) -> std::io::Result<()> {
    let mut r = Response::from_string(body).with_status_code(code);
    r.add_header(if json {
        json_header()
    } else {
        Header::from_bytes("Content-Type", "text/html; charset=utf-8")
            .expect("invariant: valid header")
    });
    r.add_header(Header::from_bytes("Cache-Control", "no-store").expect("invariant: valid header"));
    req.respond(r)
}

fn error_json(msg: &str) -> String {
    serde_json::json!({ "error": msg }).to_string()
}

fn authorised(req: &Request, token: &str) -> bool {
    let url = req.url();
    let in_query = url
        .split_once('?')
        .is_some_and(|(_, q)| q.split('&').any(|kv| kv == format!("token={token}")));
    let in_header = req
        .headers()
        .iter()
        .any(|h| h.field.equiv("Authorization") && h.value.as_str() == format!("Bearer {token}"));
    in_query || in_header
}

fn handle(mut req: Request, desk: &Desk, token: &str, obs_dim: usize) -> std::io::Result<()> {
    if !authorised(&req, token) {
        return reply(
            req,
            401,
            error_json("unauthorised: open the address `ilg` printed, with its token"),
            true,
        );
    }
    let path = req.url().split('?').next().unwrap_or("").to_string();
    match (req.method().clone(), path.as_str()) {
        (Method::Get, "/") => reply(req, 200, PAGE.to_string(), false),
        (Method::Get, "/api/status") => {
            let body = serde_json::to_string(&desk.status()).unwrap_or_default();
            reply(req, 200, body, true)
        }
        (Method::Get, "/api/pending") => {
            let body = serde_json::to_string(&desk.pending()).unwrap_or_default();
            reply(req, 200, body, true)
        }
        (Method::Post, "/api/answer") => {
            let mut body = String::new();
            let read = req.as_reader().take(MAX_BODY + 1).read_to_string(&mut body);
            if read.is_err() || body.len() as u64 > MAX_BODY {
                return reply(
                    req,
                    400,
                    error_json("the body is not UTF-8 JSON of at most 64 MiB"),
                    true,
                );
            }
            let answer: Answer = match serde_json::from_str(&body) {
                Ok(a) => a,
                Err(e) => return reply(req, 400, error_json(&format!("not an answer: {e}")), true),
            };
            match desk.answer(answer, obs_dim) {
                Ok(()) => reply(req, 200, serde_json::json!({"ok": true}).to_string(), true),
                Err(e) => reply(req, 400, error_json(&e.0), true),
            }
        }
        _ => reply(req, 404, error_json(&format!("no route {path}")), true),
    }
}
