//! Checkpoints of the edge learner: every tensor (network weights, Adam moments, replay
//! buffer) in one safetensors file, every scalar (counters, RNG states, Adam steps) in its
//! metadata. Written atomically (temporary file, then rename); a loaded learner continues
//! bit-identically (`SB3`-style save → load → compare test). The scalars are stored as one
//! sorted JSON object under the metadata key `ilg`, so the same contents give the same bytes
//! (files of earlier versions, one metadata key per scalar, still load).

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use super::adam::Adam;
use super::agent::{AcConfig, ActorCritic};
use super::edge::{EdgeState, RceEdgeLearner};
use super::replay::Replay;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// File system error.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// Not a valid checkpoint.
    #[error("{path}: not a valid ilg checkpoint: {what}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

/// The widest layer a saved network may have (the settings allow 4,096 hidden units; an
/// observation of a Gymnasium env may be wider).
const MAX_WIDTH: usize = 1 << 20;

/// Tensors and metadata being assembled for one file.
#[derive(Default)]
pub struct TensorFile {
    tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)>,
    meta: BTreeMap<String, String>,
}

/// The metadata key under which the scalars are stored together.
const META_KEY: &str = "ilg";

impl TensorFile {
    /// Adds an f32 tensor.
    pub fn f32(&mut self, name: String, data: &[f32]) {
        let bytes = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.tensors
            .push((name, Dtype::F32, vec![data.len()], bytes));
    }
    /// Adds a u64 tensor.
    pub fn u64(&mut self, name: String, data: &[u64]) {
        let bytes = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.tensors
            .push((name, Dtype::U64, vec![data.len()], bytes));
    }
    /// Adds a u8 tensor.
    pub fn u8(&mut self, name: String, data: &[u8]) {
        self.tensors
            .push((name, Dtype::U8, vec![data.len()], data.to_vec()));
    }
    /// Adds a scalar (any serde value, stored as JSON).
    pub fn meta(&mut self, key: String, value: &impl serde::Serialize) {
        let v = serde_json::to_string(value).expect("invariant: plain data serialises");
        self.meta.insert(key, v);
    }

    /// Writes the file atomically.
    pub fn write(&self, path: &Path) -> Result<(), CheckpointError> {
        let io = |cause| CheckpointError::Io {
            path: path.to_path_buf(),
            cause,
        };
        let views: Vec<(String, TensorView)> = self
            .tensors
            .iter()
            .map(|(n, d, s, b)| {
                let v = TensorView::new(*d, s.clone(), b).expect("invariant: sizes match");
                (n.clone(), v)
            })
            .collect();
        let all = serde_json::to_string(&self.meta).expect("invariant: strings serialise");
        let meta = HashMap::from([(META_KEY.to_string(), all)]);
        let bytes =
            safetensors::serialize(views, Some(meta)).map_err(|e| CheckpointError::Invalid {
                path: path.to_path_buf(),
                what: e.to_string(),
            })?;
        record_sum(path, &bytes)?;
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, bytes).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }
}

/// The file next to every safetensors file ilg writes that holds their sizes and CRC-32s, so
/// that a damaged file (which may still parse) is an error naming it when it is read.
pub const CHECKSUMS: &str = "checksums.json";

/// Sizes and CRC-32s per file name; each file keeps its newest and the one before, because a
/// kill may fall between writing checksums.json and renaming the file into place.
type Sums = BTreeMap<String, Vec<(u64, String)>>;

fn sum_of(bytes: &[u8]) -> (u64, String) {
    (
        bytes.len() as u64,
        format!("{:08x}", crc32fast::hash(bytes)),
    )
}

fn sums_path(path: &Path) -> (PathBuf, String) {
    let dir = path.parent().map_or_else(PathBuf::new, Path::to_path_buf);
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    (dir.join(CHECKSUMS), name)
}

/// Records `bytes` as the newest content of `path` in its directory's checksums.json (before
/// the file itself is written; the previous content stays accepted until the next write).
fn record_sum(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let (sums_file, name) = sums_path(path);
    let io = |cause| CheckpointError::Io {
        path: sums_file.clone(),
        cause,
    };
    let mut sums: Sums = match std::fs::read(&sums_file) {
        Ok(b) => serde_json::from_slice(&b).unwrap_or_default(),
        Err(_) => Sums::new(),
    };
    let entry = sums.entry(name).or_default();
    entry.insert(0, sum_of(bytes));
    entry.truncate(2);
    let text = serde_json::to_vec_pretty(&sums).expect("invariant: plain data serialises");
    let tmp = sums_file.with_extension("json.tmp");
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, &sums_file).map_err(io)
}

/// Checks `bytes`, read from `path`, against its directory's checksums.json (files written
/// before checksums existed, or not by ilg, have no entry and pass).
fn verify_sum(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let (sums_file, name) = sums_path(path);
    let Ok(text) = std::fs::read(&sums_file) else {
        return Ok(());
    };
    let sums: Sums = serde_json::from_slice(&text).map_err(|e| CheckpointError::Invalid {
        path: sums_file.clone(),
        what: format!("damaged checksums: {e}"),
    })?;
    let Some(known) = sums.get(&name) else {
        return Ok(());
    };
    let got = sum_of(bytes);
    if known.contains(&got) {
        return Ok(());
    }
    let want = known.first().cloned().unwrap_or_default();
    Err(CheckpointError::Invalid {
        path: path.to_path_buf(),
        what: format!(
            "damaged: {} bytes with CRC-32 {}, where {} says {} bytes with CRC-32 {}",
            got.0,
            got.1,
            sums_file.display(),
            want.0,
            want.1
        ),
    })
}

/// A checkpoint file read back.
pub struct Loaded {
    path: PathBuf,
    bytes: Vec<u8>,
    meta: HashMap<String, String>,
}

impl Loaded {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|cause| CheckpointError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        verify_sum(path, &bytes)?;
        let (_, m) = SafeTensors::read_metadata(&bytes).map_err(|e| CheckpointError::Invalid {
            path: path.to_path_buf(),
            what: e.to_string(),
        })?;
        let mut meta = m.metadata().clone().unwrap_or_default();
        if let Some(all) = meta.remove(META_KEY) {
            let inner: HashMap<String, String> =
                serde_json::from_str(&all).map_err(|e| CheckpointError::Invalid {
                    path: path.to_path_buf(),
                    what: format!("metadata {META_KEY}: {e}"),
                })?;
            meta.extend(inner);
        }
        Ok(Loaded {
            path: path.to_path_buf(),
            bytes,
            meta,
        })
    }

    pub(crate) fn invalid(&self, what: String) -> CheckpointError {
        CheckpointError::Invalid {
            path: self.path.clone(),
            what,
        }
    }

    fn raw(&self, name: &str, dtype: Dtype) -> Result<Vec<u8>, CheckpointError> {
        let st = SafeTensors::deserialize(&self.bytes).map_err(|e| self.invalid(e.to_string()))?;
        let t = st
            .tensor(name)
            .map_err(|_| self.invalid(format!("tensor {name} is missing")))?;
        if t.dtype() != dtype {
            return Err(self.invalid(format!(
                "tensor {name} is {:?}, expected {dtype:?}",
                t.dtype()
            )));
        }
        Ok(t.data().to_vec())
    }
    /// An f32 tensor.
    pub fn f32(&self, name: &str) -> Result<Vec<f32>, CheckpointError> {
        let b = self.raw(name, Dtype::F32)?;
        Ok(b.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }
    /// A u64 tensor.
    pub fn u64(&self, name: &str) -> Result<Vec<u64>, CheckpointError> {
        let b = self.raw(name, Dtype::U64)?;
        Ok(b.chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect())
    }
    /// A u8 tensor.
    pub fn u8(&self, name: &str) -> Result<Vec<u8>, CheckpointError> {
        self.raw(name, Dtype::U8)
    }
    /// A scalar.
    pub fn meta<T: serde::de::DeserializeOwned>(&self, key: &str) -> Result<T, CheckpointError> {
        let v = self
            .meta
            .get(key)
            .ok_or_else(|| self.invalid(format!("metadata {key} is missing")))?;
        serde_json::from_str(v).map_err(|e| self.invalid(format!("metadata {key}: {e}")))
    }
    /// An f32 tensor of exactly `len` values.
    /// The network saved as tensor `name` with its layer widths in meta `{name}.sizes`,
    /// checked to take `input` values and give `output` and to hold exactly the parameters
    /// its widths need (a damaged file is an error here, not an out-of-bounds panic later).
    pub fn mlp(
        &self,
        name: &str,
        input: usize,
        output: usize,
    ) -> Result<super::mlp::Mlp, CheckpointError> {
        self.mlp_of(name, &format!("{name}.sizes"), Some((input, output)))
    }

    /// The network saved as tensor `name` with its layer widths in meta `sizes_key`, checked to
    /// hold exactly the parameters its widths need and, if `dims` is given, to take and give
    /// that many values.
    pub fn mlp_of(
        &self,
        name: &str,
        sizes_key: &str,
        dims: Option<(usize, usize)>,
    ) -> Result<super::mlp::Mlp, CheckpointError> {
        let sizes: Vec<usize> = self.meta(sizes_key)?;
        let wrong = |what: String| self.invalid(format!("network {name}: {what}"));
        if sizes.len() < 2 || sizes.iter().any(|&w| w == 0 || w > MAX_WIDTH) {
            return Err(wrong(format!(
                "layer widths {sizes:?} (at least two, each 1 to {MAX_WIDTH})"
            )));
        }
        if let Some((input, output)) = dims
            && (sizes[0] != input || sizes[sizes.len() - 1] != output)
        {
            return Err(wrong(format!(
                "layer widths {sizes:?}, where this run's env needs {input} inputs and {output} \
                 outputs"
            )));
        }
        let count: usize = sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
        let params = self.f32_len(name, count)?;
        Ok(super::mlp::Mlp { sizes, params })
    }

    fn f32_len(&self, name: &str, len: usize) -> Result<Vec<f32>, CheckpointError> {
        let v = self.f32(name)?;
        if v.len() != len {
            return Err(self.invalid(format!(
                "tensor {name} has {} values, expected {len}",
                v.len()
            )));
        }
        Ok(v)
    }
}

pub(crate) fn save_adam(tf: &mut TensorFile, p: &str, a: &Adam) {
    tf.f32(format!("{p}.m"), &a.m);
    tf.f32(format!("{p}.v"), &a.v);
    tf.meta(format!("{p}.t"), &a.t);
}

pub(crate) fn load_adam(l: &Loaded, p: &str, a: &mut Adam) -> Result<(), CheckpointError> {
    a.m = l.f32_len(&format!("{p}.m"), a.m.len())?;
    a.v = l.f32_len(&format!("{p}.v"), a.v.len())?;
    a.t = l.meta(&format!("{p}.t"))?;
    Ok(())
}

/// Adds an actor-critic under the name prefix `p`.
pub fn save_ac(tf: &mut TensorFile, p: &str, ac: &ActorCritic) {
    tf.f32(format!("{p}.actor"), &ac.actor.params);
    for k in 0..2 {
        tf.f32(format!("{p}.critic{k}"), &ac.critic[k].params);
        tf.f32(format!("{p}.target{k}"), &ac.target[k].params);
        save_adam(tf, &format!("{p}.critic_opt{k}"), &ac.critic_opt[k]);
    }
    save_adam(tf, &format!("{p}.actor_opt"), &ac.actor_opt);
    save_adam(tf, &format!("{p}.alpha_opt"), &ac.alpha_opt);
    tf.meta(format!("{p}.log_alpha"), &ac.log_alpha);
    tf.meta(format!("{p}.rng"), &ac.rng);
}

/// Reads an actor-critic of configuration `cfg` saved under `p`.
pub fn load_ac(l: &Loaded, p: &str, cfg: AcConfig) -> Result<ActorCritic, CheckpointError> {
    let mut ac = ActorCritic::new(cfg, 0);
    ac.actor.params = l.f32_len(&format!("{p}.actor"), ac.actor.params.len())?;
    for k in 0..2 {
        ac.critic[k].params = l.f32_len(&format!("{p}.critic{k}"), ac.critic[k].params.len())?;
        ac.target[k].params = l.f32_len(&format!("{p}.target{k}"), ac.target[k].params.len())?;
        load_adam(l, &format!("{p}.critic_opt{k}"), &mut ac.critic_opt[k])?;
    }
    load_adam(l, &format!("{p}.actor_opt"), &mut ac.actor_opt)?;
    load_adam(l, &format!("{p}.alpha_opt"), &mut ac.alpha_opt)?;
    ac.log_alpha = l.meta(&format!("{p}.log_alpha"))?;
    ac.rng = l.meta(&format!("{p}.rng"))?;
    Ok(ac)
}

pub(crate) fn save_replay(tf: &mut TensorFile, p: &str, r: &Replay) {
    tf.f32(format!("{p}.obs"), &r.obs);
    tf.f32(format!("{p}.act"), &r.act);
    tf.f32(format!("{p}.next_obs"), &r.next_obs);
    tf.f32(format!("{p}.reward"), &r.reward);
    let term: Vec<u8> = r.terminal.iter().map(|&t| t as u8).collect();
    tf.u8(format!("{p}.terminal"), &term);
    tf.u64(format!("{p}.episode"), &r.episode);
    tf.meta(
        format!("{p}.state"),
        &(
            r.obs_dim,
            r.act_dim,
            r.capacity,
            r.len,
            r.head,
            r.current_episode,
        ),
    );
}

pub(crate) fn load_replay(l: &Loaded, p: &str) -> Result<Replay, CheckpointError> {
    let (obs_dim, act_dim, capacity, len, head, current_episode): (
        usize,
        usize,
        usize,
        usize,
        usize,
        u64,
    ) = l.meta(&format!("{p}.state"))?;
    let mut r = Replay::new(obs_dim, act_dim, capacity);
    let stored = l.f32(&format!("{p}.reward"))?.len();
    let rows = |dim: usize, what: &str| {
        stored
            .checked_mul(dim)
            .ok_or_else(|| l.invalid(format!("replay {p}: {stored} rows of {dim} {what}")))
    };
    r.obs = l.f32_len(&format!("{p}.obs"), rows(obs_dim, "observations")?)?;
    r.act = l.f32_len(&format!("{p}.act"), rows(act_dim, "actions")?)?;
    r.next_obs = l.f32_len(&format!("{p}.next_obs"), rows(obs_dim, "observations")?)?;
    r.reward = l.f32(&format!("{p}.reward"))?;
    r.terminal = l
        .u8(&format!("{p}.terminal"))?
        .iter()
        .map(|&t| t != 0)
        .collect();
    r.episode = l.u64(&format!("{p}.episode"))?;
    if r.terminal.len() != stored
        || r.episode.len() != stored
        || len > stored
        || head >= capacity.max(1)
    {
        return Err(l.invalid(format!("replay {p} is inconsistent")));
    }
    r.len = len;
    r.head = head;
    r.current_episode = current_episode;
    Ok(r)
}

impl RceEdgeLearner {
    /// Writes every edge's learner state to `path` (atomically).
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let mut tf = TensorFile::default();
        let edges: Vec<usize> = self.edges.keys().copied().collect();
        tf.meta("edges".into(), &edges);
        tf.meta("seed".into(), &self.seed);
        for (e, st) in &self.edges {
            let p = format!("edge{e}");
            save_ac(&mut tf, &p, &st.ac);
            save_replay(&mut tf, &format!("{p}.replay"), &st.replay);
            let ex: Vec<f32> = st.examples.iter().flatten().copied().collect();
            tf.f32(format!("{p}.examples"), &ex);
            tf.meta(
                format!("{p}.counters"),
                &(st.steps, st.updates, st.debt, st.examples.len()),
            );
            tf.meta(format!("{p}.explore_rng"), &st.rng);
            tf.meta(format!("{p}.dims"), &(st.ac.cfg.obs_dim, st.ac.cfg.act_dim));
        }
        tf.write(path)
    }

    /// Reads a learner saved by [`RceEdgeLearner::save`], with settings `cfg`, for an env of
    /// `dims` = (observation, action) sizes; a file saved for other sizes is an error.
    pub fn load(
        path: &Path,
        cfg: super::config::RceConfig,
        dims: (usize, usize),
    ) -> Result<Self, CheckpointError> {
        let l = Loaded::read(path)?;
        let seed: u64 = l.meta("seed")?;
        let mut learner = RceEdgeLearner::new(cfg, seed);
        let edges: Vec<usize> = l.meta("edges")?;
        for e in edges {
            let p = format!("edge{e}");
            let (od, ad): (usize, usize) = l.meta(&format!("{p}.dims"))?;
            if (od, ad) != dims {
                return Err(l.invalid(format!(
                    "edge {e} was learned on {od} observations and {ad} actions, where this \
                     run's env has {} and {}",
                    dims.0, dims.1
                )));
            }
            let c = &learner.cfg;
            let ac_cfg = super::edge::ac_config(c, od, ad);
            let (steps, updates, debt, n_ex): (u64, u64, f64, usize) =
                l.meta(&format!("{p}.counters"))?;
            let ex_len = n_ex
                .checked_mul(od)
                .ok_or_else(|| l.invalid(format!("edge {e}: {n_ex} examples")))?;
            let ex = l.f32_len(&format!("{p}.examples"), ex_len)?;
            let replay = load_replay(&l, &format!("{p}.replay"))?;
            if (replay.obs_dim, replay.act_dim) != dims {
                return Err(l.invalid(format!(
                    "edge {e}'s replay holds rows of {} observations and {} actions, where this \
                     run's env has {} and {}",
                    replay.obs_dim, replay.act_dim, dims.0, dims.1
                )));
            }
            let st = EdgeState {
                ac: load_ac(&l, &p, ac_cfg)?,
                replay,
                examples: ex.chunks_exact(od.max(1)).map(<[f32]>::to_vec).collect(),
                steps,
                updates,
                debt,
                last: Vec::new(),
                rng: l.meta(&format!("{p}.explore_rng"))?,
            };
            learner.edges.insert(e, st);
        }
        Ok(learner)
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn rng_round_trips_through_json() {
        let mut r = ChaCha8Rng::seed_from_u64(3);
        for k in 0..1001 {
            if k % 3 == 0 {
                r.next_u64();
            } else {
                r.next_u32();
            }
        }
        let j = serde_json::to_string(&r).unwrap();
        let mut b: ChaCha8Rng = serde_json::from_str(&j).unwrap();
        println!("{j}");
        assert_eq!(r.next_u64(), b.next_u64());
    }
}
