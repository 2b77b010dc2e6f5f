//! Input mutation for fuzzing what `ilg` reads: task files (text) and the files of a run
//! directory (safetensors, JSON). Used by the default suite's fuzz tests and by
//! `examples/fuzz.rs` (`bench/fuzz/run.sh`, a time-bounded run of many more cases).
//!
//! The mutations are the ones that found real bugs in this project: bytes cut, duplicated or
//! replaced by the format's punctuation, numbers made huge, negative or NaN, and for
//! safetensors headers the shapes, offsets and dtypes of a tensor rewritten.

use rand::{Rng, RngExt};

/// Pieces of TOML (and of ILG task files) spliced into a text.
const TEXT_PIECES: &[&str] = &[
    "=",
    "[",
    "]",
    "{",
    "}",
    "\"",
    ",",
    ".",
    "\n",
    "#",
    "-",
    "0",
    "1e999",
    "-1",
    "nan",
    "inf",
    "99999999999999999999",
    "9223372036854775807",
    "[[ilg.edge]]",
    "from = \"start\"",
    "landmark = {}",
    "é",
    "\0",
];

/// Numbers a mutation puts in place of a digit.
const EXTREME_NUMBERS: &[&str] = &[
    "1e308",
    "-5",
    "0",
    "18446744073709551616",
    "9223372036854775807",
    "4294967296",
    "nan",
    "1e-320",
];

/// One to five random edits of a text (a task file, or a JSON file of a run).
pub fn mutate_text(src: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut s = src.to_vec();
    for _ in 0..rng.random_range(1..6) {
        if s.is_empty() {
            break;
        }
        let at = rng.random_range(0..s.len());
        match rng.random_range(0..5) {
            0 => {
                let end = (at + rng.random_range(1..40)).min(s.len());
                s.drain(at..end);
            }
            1 => {
                let p = TEXT_PIECES[rng.random_range(0..TEXT_PIECES.len())].as_bytes();
                s.splice(at..at, p.iter().copied());
            }
            2 => {
                let set = b"=[]{}\",.#-0123456789 \n";
                s[at] = set[rng.random_range(0..set.len())];
            }
            3 => {
                let end = (at + rng.random_range(1..60)).min(s.len());
                let chunk = s[at..end].to_vec();
                s.splice(at..at, chunk);
            }
            _ => {
                if let Some(d) = s[at..].iter().position(u8::is_ascii_digit) {
                    let i = at + d;
                    let p = EXTREME_NUMBERS[rng.random_range(0..EXTREME_NUMBERS.len())];
                    s.splice(i..i + 1, p.bytes());
                }
            }
        }
    }
    s
}

/// One random edit of a safetensors file: a bit flipped, bytes set to 0 or 0xff, the file cut,
/// the header's length changed, or (most often) one tensor's shape, offsets or dtype in the
/// header rewritten, or a metadata value mutated as text, with the length prefix kept right so
/// the damage reaches the loader rather than the header parser.
pub fn mutate_safetensors(src: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut s = src.to_vec();
    if s.is_empty() {
        return s;
    }
    let header = header_of(&s);
    match (rng.random_range(0..8), header) {
        (0, _) => {
            let at = rng.random_range(0..s.len());
            s[at] ^= 1 << rng.random_range(0..8);
        }
        (1, _) => {
            let at = rng.random_range(0..s.len());
            let end = (at + rng.random_range(1..16)).min(s.len());
            let v = if rng.random_bool(0.5) { 0 } else { 0xff };
            s[at..end].fill(v);
        }
        (2, _) => {
            s.truncate(rng.random_range(0..s.len()));
        }
        (3, _) => {
            let n =
                [0u64, 1, 7, u64::MAX, s.len() as u64, s.len() as u64 + 1][rng.random_range(0..6)];
            let k = s.len().min(8);
            s[..k].copy_from_slice(&n.to_le_bytes()[..k]);
        }
        (k, Some((mut h, body))) => {
            let keys: Vec<String> = h.keys().cloned().collect();
            if keys.is_empty() {
                return s;
            }
            let key = &keys[rng.random_range(0..keys.len())];
            let entry = h.get_mut(key).expect("invariant: a listed key");
            if key == "__metadata__" {
                if let Some(m) = entry.as_object_mut() {
                    let mk: Vec<String> = m.keys().cloned().collect();
                    if !mk.is_empty() {
                        let k = &mk[rng.random_range(0..mk.len())];
                        let text = m[k].as_str().unwrap_or_default().as_bytes().to_vec();
                        let new = String::from_utf8_lossy(&mutate_text(&text, rng)).into_owned();
                        m.insert(k.clone(), serde_json::Value::String(new));
                    }
                }
            } else if let Some(t) = entry.as_object_mut() {
                let huge = [0u64, 1, 3, 1 << 20, 1 << 40, u32::MAX as u64, u64::MAX >> 1];
                match k % 3 {
                    0 => {
                        let mut shape: Vec<u64> = t
                            .get("shape")
                            .and_then(|v| serde_json::from_value(v.clone()).ok())
                            .unwrap_or_default();
                        if shape.is_empty() || rng.random_bool(0.3) {
                            shape.push(huge[rng.random_range(0..huge.len())]);
                        } else {
                            let i = rng.random_range(0..shape.len());
                            shape[i] = huge[rng.random_range(0..huge.len())];
                        }
                        t.insert("shape".into(), serde_json::json!(shape));
                    }
                    1 => {
                        let a = huge[rng.random_range(0..huge.len())];
                        let b = a.saturating_add(huge[rng.random_range(0..huge.len())]);
                        t.insert("data_offsets".into(), serde_json::json!([a, b]));
                    }
                    _ => {
                        let d = ["F32", "F64", "U8", "U64", "I32", "BF16", "BOOL", "X"]
                            [rng.random_range(0..8)];
                        t.insert("dtype".into(), serde_json::json!(d));
                    }
                }
            }
            let text = serde_json::to_vec(&h).expect("invariant: JSON values serialise");
            let mut out = (text.len() as u64).to_le_bytes().to_vec();
            out.extend_from_slice(&text);
            out.extend_from_slice(&body);
            s = out;
        }
        (_, None) => {
            let at = rng.random_range(0..s.len());
            s[at] = rng.random();
        }
    }
    s
}

/// After `file` (a path relative to the run directory `run`) was given the bytes `damaged`,
/// rewrites the checksums that cover it (checksums.json beside a safetensors file, and its
/// checkpoint's manifest.json, or result.json's `policy_file` for policy.safetensors) to match, so opening the run reaches the damaged
/// bytes instead of stopping at the checksum. Returns the files it rewrote.
pub fn match_checksums(
    run: &std::path::Path,
    file: &str,
    damaged: &[u8],
) -> std::io::Result<Vec<std::path::PathBuf>> {
    let sum = serde_json::json!({
        "bytes": damaged.len(),
        "crc32": format!("{:08x}", crc32fast::hash(damaged)),
    });
    let path = std::path::Path::new(file);
    let mut rewrote = Vec::new();
    // Every safetensors file ilg writes has its size and CRC-32 in checksums.json beside it.
    let sums = run
        .join(path.parent().unwrap_or(std::path::Path::new("")))
        .join(crate::learn::checkpoint::CHECKSUMS);
    if file.ends_with(".safetensors") && sums.exists() {
        let mut json: serde_json::Value = serde_json::from_slice(&std::fs::read(&sums)?)
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        json[name] =
            serde_json::json!([[damaged.len(), format!("{:08x}", crc32fast::hash(damaged))]]);
        std::fs::write(&sums, serde_json::to_vec(&json)?)?;
        rewrote.push(sums);
    }
    let (covering, key) = if file.starts_with("checkpoints/") {
        let dir = path.parent().unwrap_or(path);
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        (run.join(dir).join("manifest.json"), name)
    } else if file == crate::run::POLICY_FILE {
        (run.join("result.json"), None)
    } else {
        return Ok(rewrote);
    };
    let mut json: serde_json::Value = serde_json::from_slice(&std::fs::read(&covering)?)
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    match key {
        Some(name) => json[name] = sum,
        None => json["policy_file"] = sum,
    }
    std::fs::write(&covering, serde_json::to_vec(&json)?)?;
    rewrote.push(covering);
    Ok(rewrote)
}

/// Damages `copy`'s file `file` (relative to the run) with a mutation of `base`'s: safetensors
/// by [`mutate_safetensors`], anything else by [`mutate_text`]; then [`match_checksums`], so the
/// loaders see the damage. Returns the damaged bytes and the files the checksums were rewritten
/// in.
pub fn damage(
    base: &std::path::Path,
    copy: &std::path::Path,
    file: &str,
    rng: &mut impl Rng,
) -> std::io::Result<(Vec<u8>, Vec<std::path::PathBuf>)> {
    let original = std::fs::read(base.join(file))?;
    let damaged = if file.ends_with(".safetensors") {
        mutate_safetensors(&original, rng)
    } else {
        mutate_text(&original, rng)
    };
    std::fs::write(copy.join(file), &damaged)?;
    let rewrote = match_checksums(copy, file, &damaged)?;
    Ok((damaged, rewrote))
}

/// Copies the directory tree `from` to `to` (a fresh copy of a run to damage).
pub fn copy_dir(from: &std::path::Path, to: &std::path::Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let e = e?;
        let target = to.join(e.file_name());
        if e.file_type()?.is_dir() {
            copy_dir(&e.path(), &target)?;
        } else {
            std::fs::copy(e.path(), target)?;
        }
    }
    Ok(())
}

/// A safetensors file's header (as JSON) and the bytes after it.
fn header_of(s: &[u8]) -> Option<(serde_json::Map<String, serde_json::Value>, Vec<u8>)> {
    let n = u64::from_le_bytes(s.get(..8)?.try_into().ok()?) as usize;
    let h = s.get(8..8usize.checked_add(n)?)?;
    let map = serde_json::from_slice(h).ok()?;
    Some((map, s[8 + n..].to_vec()))
}

/// Two landmarks two cells apart (`examples/near.toml`): runs of it finish in a second or two.
pub const NEAR: &str = include_str!("../../../examples/near.toml");

/// The files of a finished baseline run that the baseline fuzz damages.
pub const BASELINE_FILES: [&str; 4] = [
    crate::run::POLICY_FILE,
    "run.json",
    "task.toml",
    crate::learn::checkpoint::CHECKSUMS,
];

/// The files of a stopped Diffusion Policy or HRM run that the resume fuzz damages. Not its
/// run.json: a budget made huge there is a long run asked for, not a fault (run.json's checks
/// are fuzzed through the finished runs).
pub const RESUME_FILES: [&str; 3] = [
    "checkpoint.safetensors",
    "task.toml",
    crate::learn::checkpoint::CHECKSUMS,
];

/// Baseline runs of [`NEAR`] for the fuzz to damage, tiny and quick: finished BC, Diffusion
/// Policy and HRM runs (`finished`), and Diffusion Policy and HRM runs stopped after their first
/// checkpoint, as a kill would leave them (`stopped`, to be resumed).
pub struct BaselineRuns {
    /// bc, dp, hrm.
    pub finished: [std::path::PathBuf; 3],
    /// dp, hrm.
    pub stopped: [std::path::PathBuf; 2],
}

/// Makes [`BaselineRuns`] under `root`.
pub fn baseline_runs(root: &std::path::Path) -> Result<BaselineRuns, crate::run::RunError> {
    use crate::baseline::diffusion::DiffusionConfig;
    use crate::baseline::diffusion_run::{DiffusionInfo, run_diffusion};
    use crate::baseline::{BcInfo, HrmInfo, bc::BcConfig, hrm::HrmConfig, run_bc, run_hrm};
    let task = crate::spec::Task::parse(std::path::Path::new("near.toml"), NEAR)
        .map_err(|e| crate::run::RunError::Dir(e.to_string()))?;
    let header = || crate::run::RunHeader::now(0, &task, 0);
    let d = |name: &str| root.join(name);
    let bc = BcInfo {
        header: header(),
        bc: BcConfig {
            demos: 5,
            val_demos: 1,
            hidden: 16,
            eval_every: 100,
            max_steps: 200,
            ..BcConfig::default()
        },
    };
    run_bc(&task, NEAR, &bc, &d("bc"), 2, &mut |_, _| {})?;
    let dp = DiffusionInfo {
        header: header(),
        diffusion: DiffusionConfig {
            demos: 5,
            val_demos: 1,
            down_dims: vec![8, 16, 16],
            step_embed: 8,
            epochs: 2,
            batch_size: 16,
            ..DiffusionConfig::default()
        },
    };
    let dp_run = |dir: &std::path::Path, stop_after: Option<usize>| {
        let mut progress = |row: &crate::baseline::diffusion_run::DiffusionRow, _: bool| {
            stop_after.is_none_or(|n| row.epoch < n)
        };
        run_diffusion(dir, Some((&task, NEAR, &dp)), 2, &mut progress, &mut |_| {})
    };
    dp_run(&d("dp"), None)?;
    dp_run(&d("dp-stopped"), Some(1))?;
    let hrm = HrmInfo {
        header: header(),
        hrm: HrmConfig {
            hidden: 8,
            meta_hidden: 8,
            batch_size: 8,
            meta_batch_size: 4,
            random_steps: 100,
            budget_steps: 600,
            eval_every: 300,
            ..HrmConfig::default()
        },
    };
    run_hrm(&d("hrm"), Some((&task, NEAR, &hrm)), 2, &mut |_| true)?;
    run_hrm(&d("hrm-stopped"), Some((&task, NEAR, &hrm)), 2, &mut |_| {
        false
    })?;
    Ok(BaselineRuns {
        finished: [d("bc"), d("dp"), d("hrm")],
        stopped: [d("dp-stopped"), d("hrm-stopped")],
    })
}

/// Resumes the stopped baseline run in `dir` (Diffusion Policy or HRM, by its run.json) up to
/// its next checkpoint (its end, for the stopped runs of [`baseline_runs`]), evaluating over 2
/// rollouts.
pub fn resume_baseline(dir: &std::path::Path) -> Result<(), crate::run::RunError> {
    let (kind, _) = crate::run::dir::RunKind::read(dir)?;
    match kind {
        crate::run::dir::RunKind::Diffusion => {
            crate::baseline::diffusion_run::run_diffusion(
                dir,
                None,
                2,
                &mut |_, _| false,
                &mut |_| {},
            )?;
        }
        crate::run::dir::RunKind::Hrm => {
            crate::baseline::run_hrm(dir, None, 2, &mut |_| false)?;
        }
        other => {
            return Err(crate::run::RunError::Dir(format!(
                "{}: a {other:?} run is not resumed here",
                dir.display()
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn mutations_change_their_input_and_keep_headers_readable() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut tf = crate::learn::checkpoint::TensorFile::default();
        tf.f32("w".into(), &[1.0, 2.0, 3.0]);
        tf.meta("k".into(), &7u32);
        let path = std::env::temp_dir().join(format!("ilg-fuzz-{}.st", std::process::id()));
        tf.write(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        let mut changed = 0;
        let mut readable = 0;
        for _ in 0..200 {
            let m = mutate_safetensors(&bytes, &mut rng);
            changed += usize::from(m != bytes);
            readable += usize::from(header_of(&m).is_some());
        }
        assert!(changed > 150, "{changed} of 200 changed");
        assert!(readable > 80, "{readable} of 200 keep a parseable header");
        let t = b"a = 1\nb = [2, 3]\n";
        assert!((0..50).any(|_| mutate_text(t, &mut rng) != t));
    }
}
