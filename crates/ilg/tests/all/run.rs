//! Runs: resume after a kill equals an uninterrupted run; run directory contents.

use ilg::run::{Run, RunInfo};
use ilg::spec::Task;
use std::path::{Path, PathBuf};

const TINY: &str = "name = \"TinyRooms\"
[env.point-maze]
layout = { map = [\"#######\", \"#..#..#\", \"#.....#\", \"#..#..#\", \"#######\"] }
maze_size_scaling = 0.6
start = { cell = [2, 1] }
[ilg]
source = \"S\"
[[ilg.vertex]]
name = \"S\"
landmark = { cell = [2, 1] }
[[ilg.vertex]]
name = \"M\"
landmark = { cell = [2, 3] }
[[ilg.vertex]]
name = \"G\"
landmark = { cell = [2, 5] }
[[ilg.edge]]
from = \"S\"
to = \"M\"
[[ilg.edge]]
from = \"M\"
to = \"G\"
[planner]
episode_length = 40
interval_length = 400
intervals_limit = 3
estimation_queries = 4
budget_steps = 8000
[learner]
hidden = 16
batch_size = 16
random_steps = 100
";

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ilg-run-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn start(dir: &Path) -> Run {
    let task = Task::parse(Path::new("tiny.toml"), TINY).unwrap();
    let info = start_info(&task);
    Run::create(task, TINY, info, dir).unwrap()
}

/// The run.json settings of a test run of `task`, seed 11.
fn start_info(task: &Task) -> RunInfo {
    RunInfo {
        header: ilg::run::RunHeader::now(11, task, 5),
        overrides: vec![],
        planner: task.planner.clone(),
        learner: task.learner.clone(),
        kernels: String::new(),
        teacher: "simulated".into(),
        resumes: Vec::new(),
    }
}

#[test]
fn a_runs_other_builds_are_those_that_resumed_it_besides_its_own() {
    let task = Task::parse(Path::new("tiny.toml"), TINY).unwrap();
    let mut info = start_info(&task);
    assert_eq!(info.header.build, ilg::build());
    info.header.build = "0.1.0, git a".into();
    let at = |build: &str, env_steps| ilg::run::Resume {
        build: build.into(),
        env_steps,
        unix_s: 0,
    };
    info.resumes = vec![
        at("0.1.0, git a", 10),
        at("0.1.0, git b (modified)", 20),
        at("0.1.0, git a", 30),
        at("0.1.0, git b (modified)", 40),
        at("0.1.0, git c", 50),
    ];
    assert_eq!(
        info.other_builds(),
        [("0.1.0, git b (modified)", 20), ("0.1.0, git c", 50)]
    );
    // A run from before builds were recorded has nothing to compare with.
    info.header.build.clear();
    assert!(info.other_builds().is_empty());
}

#[test]
fn a_run_killed_after_its_first_interval_and_resumed_equals_an_uninterrupted_one() {
    let (a, b) = (tmp("a"), tmp("b"));
    let whole = start(&a).run(0, |_| {}).unwrap();
    {
        let mut killed = start(&b);
        assert!(killed.step().unwrap().is_some());
        // Dropped here: only what the first interval wrote to disk survives.
    }
    let mut resumed = Run::open(&b).unwrap();
    assert_eq!(
        resumed.planner.trace.len(),
        1,
        "resumed at the checkpoint of interval 1"
    );
    let rest = resumed.run(0, |_| {}).unwrap();
    let strip = |dir: &Path| -> Vec<_> {
        Run::open(dir)
            .unwrap()
            .metrics
            .iter()
            .map(|m| m.without_time())
            .collect()
    };
    let (ma, mb) = (strip(&a), strip(&b));
    assert!(
        ma.len() >= 3,
        "the tiny budget allows several intervals: {}",
        ma.len()
    );
    assert_eq!(ma, mb);
    assert_eq!(whole.outcome, rest.outcome);
    assert_eq!(whole.teacher, rest.teacher);
    assert_eq!(whole.eval, rest.eval);
    assert_eq!(
        std::fs::read(a.join("trace.jsonl")).unwrap(),
        std::fs::read(b.join("trace.jsonl")).unwrap()
    );
    assert_eq!(
        std::fs::read(a.join("teacher.jsonl")).unwrap(),
        std::fs::read(b.join("teacher.jsonl")).unwrap()
    );
    // The final path policy is written exactly when a final was reached, the same in both.
    assert_eq!(a.join("policy.safetensors").exists(), whole.eval.is_some());
    assert_eq!(b.join("policy.safetensors").exists(), whole.eval.is_some());
    if whole.eval.is_some() {
        assert_eq!(
            std::fs::read(a.join("policy.safetensors")).unwrap(),
            std::fs::read(b.join("policy.safetensors")).unwrap()
        );
    }
    // One checkpoint is kept; no temporary files are left behind.
    let ckpts: Vec<_> = std::fs::read_dir(b.join("checkpoints")).unwrap().collect();
    assert_eq!(ckpts.len(), 1);
    for f in std::fs::read_dir(&b).unwrap() {
        let name = f.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.ends_with(".tmp"), "{name}");
    }
    let csv = std::fs::read_to_string(b.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with("env_steps,interval,edge,planner/estimate"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), ma.len() + 1);
    std::fs::remove_dir_all(&a).ok();
    std::fs::remove_dir_all(&b).ok();
}

#[test]
fn a_new_run_refuses_a_directory_that_holds_a_run() {
    let d = tmp("exists");
    let mut r = start(&d);
    r.step().unwrap();
    let task = Task::parse(Path::new("tiny.toml"), TINY).unwrap();
    let info = RunInfo {
        header: ilg::run::RunHeader::now(1, &task, 5),
        overrides: vec![],
        planner: task.planner.clone(),
        learner: task.learner.clone(),
        kernels: String::new(),
        teacher: "simulated".into(),
        resumes: Vec::new(),
    };
    let err = Run::create(task, TINY, info, &d)
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("ilg resume"), "{err}");
    std::fs::remove_dir_all(&d).ok();
}

/// The whole pipeline learns: three seeds of the two-room task, the best ≥ 0.9 and the mean
/// ≥ 0.6. One seed is a coin toss under any change of arithmetic (12 seeds per build in
/// `docs/learners.md`: ≥ 0.9 in 9 of 12 with both the libm and the vmath actor, and 2 and 1
/// runs that never reached the final).
#[test]
fn a_tiny_two_room_task_trains_to_90_percent_success_within_its_budget() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/two-rooms.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let mut rates = Vec::new();
    for seed in 0..3 {
        let task = Task::parse(Path::new(path), &text).unwrap();
        let budget = task.planner.budget_steps;
        let info = RunInfo {
            header: ilg::run::RunHeader::now(seed, &task, 100),
            overrides: vec![],
            planner: task.planner.clone(),
            learner: task.learner.clone(),
            kernels: String::new(),
            teacher: "simulated".into(),
            resumes: Vec::new(),
        };
        let d = tmp(&format!("two-rooms-{seed}"));
        let mut run = Run::create(task, &text, info, &d).unwrap();
        let result = run.run(0, |_| {}).unwrap();
        assert!(result.outcome.steps.total() <= budget);
        let rate = run.evaluate(500).map_or(0.0, |e| e.success_rate);
        println!(
            "two rooms seed {seed}: success {rate} after {} intervals, {} env steps",
            result.outcome.intervals,
            result.outcome.steps.total()
        );
        rates.push(rate);
        std::fs::remove_dir_all(&d).ok();
    }
    let best = rates.iter().cloned().fold(0.0, f64::max);
    let mean = rates.iter().sum::<f64>() / rates.len() as f64;
    assert!(
        best >= 0.9 && mean >= 0.6,
        "success of seeds 0-2: {rates:?}"
    );
}

/// Two landmarks two cells apart: a run reaches its final in about a second.
const NEAR: &str = include_str!("../../../../examples/near.toml");

/// A finished run of NEAR in `dir` (no evaluations during training), and its result.
fn finished_near_run(dir: &Path) -> ilg::run::RunResult {
    let task = Task::parse(Path::new("near.toml"), NEAR).unwrap();
    let mut info = start_info(&task);
    info.header.eval_episodes = 0;
    Run::create(task, NEAR, info, dir)
        .unwrap()
        .run(5, |_| {})
        .unwrap()
}

/// Fuzzing the run loaders: hundreds of damaged copies of a finished run's files (a
/// checkpoint's state.json and safetensors, policy.safetensors, result.json, run.json,
/// trace.jsonl), each with its checksum rewritten to match so the damage reaches the loaders, are
/// opened, evaluated, drawn as `ilg render` picks its policy, evaluated from the saved policy and printed as `ilg trace` prints them: every case ends in a value or an error, never a panic. The
/// seed changes per run unless ILG_FUZZ_SEED fixes it (`bench/fuzz/run.sh` runs many more).
#[test]
fn damaged_run_files_with_matching_checksums_never_panic_the_loaders() {
    use rand::SeedableRng;
    let seed = crate::fuzz_seed();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let base = tmp("fuzz-base");
    let done = finished_near_run(&base);
    assert!(done.path.is_some(), "the run reaches its final");
    let ckpt = ilg::run::latest_checkpoint(&base).unwrap().unwrap();
    let ckpt = ckpt.file_name().unwrap().to_string_lossy().into_owned();
    let files = [
        format!("checkpoints/{ckpt}/state.json"),
        format!("checkpoints/{ckpt}/learner.safetensors"),
        format!("checkpoints/{ckpt}/policies.safetensors"),
        "policy.safetensors".into(),
        "result.json".into(),
        "run.json".into(),
        "trace.jsonl".into(),
    ];
    let copy = tmp("fuzz-copy");
    for k in 0..600 {
        let f = &files[k % files.len()];
        std::fs::remove_dir_all(&copy).ok();
        ilg::fuzz::copy_dir(&base, &copy).unwrap();
        ilg::fuzz::damage(&base, &copy, f, &mut rng).unwrap();
        let r = std::panic::catch_unwind(|| {
            if let Ok(run) = Run::open(&copy) {
                let _ = run.evaluate(2);
                // `ilg render`'s pick: the final policy, and each edge as it is now.
                for e in std::iter::once(None).chain((0..run.task.ilg.edges.len()).map(Some)) {
                    if let Ok((p, _)) = run.shown_policy(e) {
                        drop(run.policy_rollouts(&p, 1));
                    }
                }
            }
            let _ = ilg::run::evaluate_saved(&copy, 2);
            // `ilg trace`: every record and the outcome drawn by name.
            if let Ok(t) = ilg::run::read_trace(&copy) {
                drop(t.text(&copy, false));
            }
        });
        assert!(r.is_ok(), "seed {seed}, case {k}: damage to {f} panicked");
    }
    for d in [base, copy] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// `ilg trace` reads a run's trace and outcome by name; a record or outcome naming a vertex or
/// edge outside the run's ILG is refused, naming the file and line, before anything is drawn.
#[test]
fn the_trace_reader_refuses_ids_outside_the_graph() {
    let base = tmp("trace-base");
    let done = finished_near_run(&base);
    let t = ilg::run::read_trace(&base).unwrap();
    assert_eq!(t.trace.len(), done.outcome.intervals);
    let view = ilg::planner::TraceView { ilg: &t.task.ilg };
    let text = view.record(&t.trace[0]);
    assert!(text.starts_with("interval   1  edge "), "{text}");
    let r = t.result.as_ref().expect("finished");
    assert_eq!(r.outcome, done.outcome);
    assert!(view.outcome(&r.outcome, 0.8).contains("path: "));
    // Damaged copies: one id out of range at a time.
    let copy = tmp("trace-copy");
    let edit = |file: &str, f: &dyn Fn(&mut serde_json::Value)| {
        std::fs::remove_dir_all(&copy).ok();
        ilg::fuzz::copy_dir(&base, &copy).unwrap();
        let p = copy.join(file);
        let text = std::fs::read_to_string(&p).unwrap();
        let first = text.lines().next().unwrap();
        let mut v: serde_json::Value = serde_json::from_str(first).unwrap();
        f(&mut v);
        let rest: String = text.lines().skip(1).map(|l| format!("\n{l}")).collect();
        std::fs::write(&p, format!("{v}{rest}\n")).unwrap();
        match ilg::run::read_trace(&copy) {
            Ok(_) => panic!("{file}: accepted"),
            Err(e) => e.to_string(),
        }
    };
    let vertices = t.task.ilg.len() as u64;
    for (what, f) in [
        (
            "edge",
            &(|v: &mut serde_json::Value| v["edge"] = 99.into()) as &dyn Fn(&mut _),
        ),
        ("explored", &|v: &mut serde_json::Value| {
            v["sets"]["explored"] = vec![0u64, 99].into()
        }),
        ("learned", &|v: &mut serde_json::Value| {
            v["sets"]["learned"] = vec![99u64].into()
        }),
        ("score", &|v: &mut serde_json::Value| {
            v["scores"][0][0] = 99.into()
        }),
        ("reach", &|v: &mut serde_json::Value| {
            v["reach"] = vec![0.5; vertices as usize + 1].into()
        }),
    ] {
        let e = edit("trace.jsonl", f);
        assert!(
            e.contains("trace.jsonl line 1") && e.contains("does not fit"),
            "{what}: {e}"
        );
    }
    let whole = |file: &str, f: &dyn Fn(&mut serde_json::Value)| {
        std::fs::remove_dir_all(&copy).ok();
        ilg::fuzz::copy_dir(&base, &copy).unwrap();
        let p = copy.join(file);
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(&p, v.to_string()).unwrap();
        ilg::run::read_trace(&copy).err().map(|e| e.to_string())
    };
    let e = whole("result.json", &|v| {
        v["outcome"]["final_vertex"] = vertices.into()
    });
    assert!(
        e.as_deref()
            .is_some_and(|e| e.contains("outside the run's ILG")),
        "{e:?}"
    );
    let e = whole("result.json", &|v| {
        v["outcome"]["path"] = vec![99u64].into()
    });
    assert!(
        e.as_deref()
            .is_some_and(|e| e.contains("outside the run's ILG")),
        "{e:?}"
    );
    for d in [base, copy] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn plain_rce_spends_its_budget_without_a_query_and_resumes_to_the_same_result() {
    use ilg::baseline::rce::{RceVariant, end_to_end_task};
    let base = Task::parse(Path::new("tiny.toml"), TINY).unwrap();
    let text = end_to_end_task(&base, TINY, 20, RceVariant::Plain).unwrap();
    let mut task = Task::parse(Path::new("tiny-rce.toml"), &text).unwrap();
    task.apply_override("planner.budget_steps=2000").unwrap();
    let open = |dir: &Path| Run::create(task.clone(), &text, start_info(&task), dir).unwrap();
    let (a, b) = (tmp("rce-a"), tmp("rce-b"));
    let whole = open(&a).run(50, |_| {}).unwrap();
    {
        let mut killed = open(&b);
        assert!(killed.step().unwrap().is_some());
    }
    let rest = Run::open(&b).unwrap().run(50, |_| {}).unwrap();
    // The whole budget, no early stop (intervals_limit 3 does not apply either), no query.
    assert_eq!(whole.outcome.steps.total(), 2000);
    assert_eq!(whole.outcome.steps.estimation, 0);
    assert_eq!(
        whole.outcome.intervals, 5,
        "2000 steps of 400-step intervals"
    );
    assert_eq!(whole.teacher.queries, 0);
    assert!(
        !std::fs::read_to_string(a.join("teacher.jsonl"))
            .unwrap()
            .contains("query")
    );
    // The final policy is the last interval's, over the original task's evaluation horizon.
    assert_eq!(whole.horizons, Some(vec![80]));
    let eval = whole.eval.clone().expect("the final policy is evaluated");
    assert_eq!((eval.episodes, eval.horizon), (50, 2 * (40 + 15)));
    assert_eq!((whole.outcome, whole.eval), (rest.outcome, rest.eval));
    assert_eq!(
        std::fs::read(a.join("policy.safetensors")).unwrap(),
        std::fs::read(b.join("policy.safetensors")).unwrap()
    );
    for d in [a, b] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// Heads right at full speed from starts below the corridor's centre line (reaching S, M and G
/// of TINY in a straight line), and acts with `inner` elsewhere. Counts the rows it acts for.
#[derive(Clone)]
struct RightBelow<P> {
    inner: P,
    calls: std::rc::Rc<std::cell::Cell<usize>>,
}

impl<P: ilg::planner::Policy> ilg::planner::Policy for RightBelow<P> {
    fn act(&self, obs: &[f64], a: &mut [f64]) {
        self.act_batch(obs, 1, a);
    }

    fn act_batch(&self, obs: &[f64], n: usize, actions: &mut [f64]) {
        self.calls.set(self.calls.get() + n);
        if n == 1 {
            self.inner.act(obs, actions);
        } else {
            self.inner.act_batch(obs, n, actions);
        }
        for (o, a) in obs
            .chunks_exact(obs.len() / n)
            .zip(actions.chunks_exact_mut(2))
        {
            if o[1] < 0.0 {
                a.copy_from_slice(&[1.0, 0.0]);
            }
        }
    }
}

#[test]
fn an_evaluation_drops_each_settled_rollout_and_gives_the_full_result() {
    use ilg::env::Env;
    use ilg::learn::edge::RcePolicy;
    use ilg::learn::mlp::Mlp;
    use ilg::planner::PathPolicy;
    use ilg::run::eval::{EvalPlan, evaluate_path};
    use rand::SeedableRng;
    let task = Task::parse(Path::new("tiny.toml"), TINY).unwrap();
    let mt = ilg::run::maze_task::MazeTask::new(&task).unwrap();
    let inside = |v: usize, obs: &[f64], _: &[f64]| mt.disks[v].is_some_and(|d| d.contains(obs));
    let calls = std::rc::Rc::new(std::cell::Cell::new(0));
    // Half the starts head straight to G and settle early; the others follow an untrained
    // actor network, run to the horizon, and are batched in shrinking batches: their actions
    // must not depend on which other rows share the batch.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let net = Mlp::new(&[4, 32, 32, 4], &mut rng);
    // The policy as a path policy of horizon h (the same actions whatever h: one segment).
    let right_below = |h: usize| {
        PathPolicy::default().then(
            RightBelow {
                inner: RcePolicy::new(net.clone()),
                calls: calls.clone(),
            },
            h,
        )
    };
    let policy = right_below(50);
    let (episodes, horizon) = (24, 300);
    let plan = EvalPlan {
        episodes,
        horizon,
        seed0: 3,
    };
    // The rollouts of `plan` with policy `p` and final landmarks `finals`.
    let eval = |p: &PathPolicy<RightBelow<RcePolicy>>, finals: &[usize]| {
        evaluate_path(&mut mt.env.clone(), p, &mt.route, finals, &inside, plan)
    };
    let got = eval(&policy, &task.ilg.finals);
    let batched = calls.replace(0);
    // The same rollouts one by one over the whole horizon.
    let mut env = mt.env.clone();
    let (mut obs, mut a) = (vec![0.0; env.obs_dim()], vec![0.0; env.act_dim()]);
    let (mut wins, mut reach) = (0, vec![0usize; mt.route.len()]);
    // Rollouts in G, and in the middle landmark M, after t steps, per t.
    let mut in_g = vec![0usize; horizon + 1];
    let mut in_m = vec![0usize; horizon + 1];
    // Rollouts that have reached M by step t.
    let mut m_by = vec![0usize; horizon + 1];
    let m = mt.route[1];
    for k in 0..episodes {
        env.reset(3 + k as u64, &mut obs);
        let mut hit: Vec<bool> = mt.route.iter().map(|&v| inside(v, &obs, &[])).collect();
        let mut won = task.ilg.finals.iter().any(|&f| inside(f, &obs, &[]));
        for t in 0..horizon {
            policy.act(t, &obs, &mut a);
            env.step(&a, &mut obs);
            for (h, &v) in hit.iter_mut().zip(&mt.route) {
                *h |= inside(v, &obs, &[]);
            }
            let now = task.ilg.finals.iter().any(|&f| inside(f, &obs, &[]));
            won |= now;
            in_g[t + 1] += usize::from(now);
            in_m[t + 1] += usize::from(inside(m, &obs, &[]));
            m_by[t + 1] += usize::from(hit[1]);
        }
        wins += won as usize;
        for (r, h) in reach.iter_mut().zip(&hit) {
            *r += *h as usize;
        }
    }
    assert!(
        0 < wins && wins < episodes,
        "{wins} of {episodes} reach G: the test needs both kinds"
    );
    assert_eq!(got.success_rate, wins as f64 / episodes as f64);
    let want: Vec<_> = mt
        .route
        .iter()
        .zip(&reach)
        .map(|(&v, &r)| (v, r as f64 / episodes as f64))
        .collect();
    assert_eq!(got.reach, want);
    assert_eq!(got.horizon, horizon);
    // In G after the path policy's 50 steps: what an estimate would ask.
    assert!(in_g[50] > 0, "some rollouts are in G at step 50");
    assert_eq!(
        got.at_horizon.map(|a| (a.step, a.in_final)),
        Some((50, in_g[50] as f64 / episodes as f64))
    );
    // Every rollout that reached G left the batch early: the batch acted for fewer rows than
    // the one-by-one reference, by at least 100 steps per winner (the winners reach G at steps 46–50 of 300).
    assert_eq!(calls.get(), episodes * horizon);
    assert!(
        batched + 100 * wins <= episodes * horizon,
        "{batched} rows acted for in the batch, {} one by one",
        episodes * horizon
    );
    // The policy as two segments of s and rest steps (the same actions).
    let two_segments = |s: usize, rest: usize| {
        let (p, _) = right_below(rest).segments.pop().unwrap();
        right_below(s).then(p, rest)
    };
    // The same rollouts asked about after 47 steps (a shorter path horizon; the last segment
    // acts on): the winners that reach G at steps 48-50 count as not there yet.
    let short = right_below(47);
    let early = eval(&short, &task.ilg.finals);
    assert_eq!(early.success_rate, got.success_rate);
    assert!(
        in_g[47] < in_g[50],
        "{} in G at 47, {} at 50",
        in_g[47],
        in_g[50]
    );
    assert_eq!(
        early.at_horizon.map(|a| (a.step, a.in_final)),
        Some((47, in_g[47] as f64 / episodes as f64))
    );
    // M as the final: rollouts pass through it on their way to G, so fewer are in it after
    // 50 steps than ever reached it: the question is where a rollout is then, not whether it
    // got there (and a rollout that left the batch early is judged where it was at step 50).
    let through = eval(&policy, &[m]);
    assert_eq!(through.reach, got.reach);
    assert!(in_m[50] as f64 / (episodes as f64) < through.success_rate);
    assert_eq!(
        through.at_horizon.map(|a| a.in_final),
        Some(in_m[50] as f64 / episodes as f64)
    );
    // One segment for a path of two edges: no segment ends to report.
    assert!(got.segment_ends.is_empty());
    // The same actions as two segments, S -> M for s steps and M -> G for 50 - s, with s a
    // step at which some rollouts are in M and some that reached it have left it again: each
    // segment's end is judged where the rollouts are then.
    let s = (1..50)
        .find(|&t| 0 < in_m[t] && in_m[t] < m_by[t])
        .expect("a step with rollouts in M and rollouts past it");
    let two = two_segments(s, 50 - s);
    let split = eval(&two, &task.ilg.finals);
    assert_eq!(split.success_rate, got.success_rate);
    assert_eq!(split.at_horizon, got.at_horizon);
    let n = episodes as f64;
    let ends: Vec<_> = split
        .segment_ends
        .iter()
        .map(|e| (e.vertex, e.step, e.in_it))
        .collect();
    assert_eq!(
        ends,
        [
            (m, s, in_m[s] as f64 / n),
            (mt.route[2], 50, in_g[50] as f64 / n)
        ]
    );
    // A segment that ends at or after the evaluation's last step is not reported.
    let long = two_segments(s, horizon);
    let late = eval(&long, &task.ilg.finals);
    assert_eq!(late.segment_ends.len(), 1);
    assert_eq!(late.at_horizon, None);
}

/// The quick profile scales the planner's interval counts with its shorter intervals, so that
/// an edge is frozen after the task file's edge steps and the score weighs them alike.
#[test]
fn the_quick_profile_scales_the_interval_counts_to_its_intervals() {
    use ilg::planner::PlannerConfig;
    let paper = PlannerConfig::default();
    assert_eq!(
        (paper.interval_length, paper.intervals_limit),
        (100_000, 100)
    );
    assert_eq!(
        ilg::run::quick_profile(&paper),
        [
            "learner.hidden=64",
            "planner.interval_length=20000",
            "planner.intervals_limit=500",
            "planner.exploitation_bonus=505.0",
            "planner.edge_extension_penalty=15.0",
        ]
    );
    let long = PlannerConfig {
        interval_length: 50_000,
        intervals_limit: 7,
        ..PlannerConfig::default()
    };
    assert_eq!(
        ilg::run::quick_profile(&long)[2..],
        [
            "planner.intervals_limit=18",
            "planner.exploitation_bonus=252.5",
            "planner.edge_extension_penalty=7.5",
        ]
    );
    // Intervals of 20k or shorter keep their counts.
    for interval_length in [20_000, 5_000] {
        let p = PlannerConfig {
            interval_length,
            ..PlannerConfig::default()
        };
        assert_eq!(ilg::run::quick_profile(&p).len(), 2);
    }
    // Every override applies to a task as it stands.
    let mut t = ilg::spec::Task::resolve("diagonal-maze-3x3").unwrap();
    for o in ilg::run::quick_profile(&t.planner) {
        t.apply_override(&o).unwrap();
    }
    assert_eq!(
        (t.planner.intervals_limit, t.planner.exploitation_bonus),
        (500, 505.0)
    );
}

/// `ilg plot --metric`: a metrics.csv column as a curve over env steps, the same numbers the run
/// recorded; the training reach is a fraction for every interval of a task whose landmarks all
/// have rules; a column that is not there is named with those that are.
#[test]
fn a_metric_curve_is_the_column_the_run_recorded() {
    let d = tmp("metric-curve");
    let mut run = start(&d);
    for _ in 0..3 {
        run.step().unwrap().expect("the planner goes on");
    }
    let rows = run.metrics.clone();
    drop(run);
    let reached = ilg::report::plot::run_metric_curve(&d, "train/reached").unwrap();
    let want: Vec<(u64, f64)> = rows
        .iter()
        .map(|r| {
            (
                r.env_steps,
                r.reached.expect("TinyRooms' landmarks all have rules"),
            )
        })
        .collect();
    assert_eq!(reached.curve, want);
    assert!(want.iter().all(|p| (0.0..=1.0).contains(&p.1)), "{want:?}");
    let est = ilg::report::plot::run_metric_curve(&d, "planner/estimate").unwrap();
    let want: Vec<(u64, f64)> = rows
        .iter()
        .filter_map(|r| r.estimate.map(|e| (r.env_steps, e)))
        .collect();
    assert_eq!(est.curve, want);
    assert_eq!(est.label, reached.label);
    let err = ilg::report::plot::run_metric_curve(&d, "train/nope")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no column \"train/nope\"") && err.contains("train/reached"),
        "{err}"
    );
    std::fs::remove_dir_all(&d).ok();
}

/// `Run::peek` (what `ilg plot` and `ilg graph` read) gives the planner and curve `Run::open`
/// does, without the learner: it reads a run whose learner file is damaged, which `Run::open`
/// refuses; a damaged state.json is an error naming it.
#[test]
fn peeking_at_a_run_reads_its_record_without_its_learner() {
    let d = tmp("peek");
    let mut run = start(&d);
    for _ in 0..2 {
        run.step().unwrap().expect("the planner goes on");
    }
    drop(run);
    let opened = Run::open(&d).unwrap();
    let seen = Run::peek(&d).unwrap();
    assert_eq!(seen.metrics.len(), 2);
    assert_eq!(seen.curve().curve, opened.curve().curve);
    assert_eq!(seen.curve().label, opened.curve().label);
    assert_eq!(seen.planner, opened.planner);
    drop(opened);
    let ckpt = ilg::run::latest_checkpoint(&d).unwrap().unwrap();
    // Flips bits of the middle byte of a checkpoint file.
    let damage = |name: &str, bits: u8| {
        let path = ckpt.join(name);
        let mut bytes = std::fs::read(&path).unwrap();
        let k = bytes.len() / 2;
        bytes[k] ^= bits;
        std::fs::write(&path, &bytes).unwrap();
    };
    damage("learner.safetensors", 0xff);
    assert!(Run::open(&d).is_err(), "a damaged learner file is refused");
    assert_eq!(Run::peek(&d).unwrap().metrics.len(), 2);
    damage("state.json", 0x01);
    let err = Run::peek(&d)
        .err()
        .expect("a damaged state.json")
        .to_string();
    assert!(
        err.contains("state.json") && err.contains("damaged"),
        "{err}"
    );
    std::fs::remove_dir_all(&d).ok();
}

/// NEAR's corridor made longer, with a landmark C beyond B: after A -> B is frozen (its
/// interval limit, 6) the path policy to C is adopted with its first estimate above 0, and
/// intervals that do not beat it keep it; success_threshold 1 keeps the run going (an estimate
/// never exceeds 1).
fn near_abc() -> String {
    NEAR.replace("\"#....#\"", "\"#......#\"")
        .replace("\"######\"", "\"########\"")
        .replace(
            "[[ilg.edge]]",
            "[[ilg.vertex]]\nname = \"C\"\nlandmark = { cell = [1, 5] }\n\n\
             [[ilg.edge]]\nfrom = \"B\"\nto = \"C\"\n\n[[ilg.edge]]",
        )
        .replace(
            "[planner]\n",
            "[planner]\nsuccess_threshold = 1.0\nestimation_queries = 30\nintervals_limit = 6\n",
        )
        .replace("budget_steps = 24000", "budget_steps = 60000")
}

/// Once the planner settles an edge it is never trained again: its learner drops the edge's
/// transitions (networks kept), the checkpoint no longer carries them, and a run killed after
/// that and resumed still equals the uninterrupted run.
#[test]
fn a_settled_edge_drops_its_replay_and_the_run_resumes_the_same() {
    let (a, b) = (tmp("release-a"), tmp("release-b"));
    let src = near_abc();
    let make = |d: &Path| {
        let task = Task::parse(Path::new("near.toml"), &src).unwrap();
        let info = start_info(&task);
        Run::create(task, &src, info, d).unwrap()
    };
    let mut whole = make(&a);
    let g = whole.task.ilg.clone();
    let edge = |from: &str| {
        (0..g.edges.len())
            .find(|&e| g.name(g.edges[e].from) == from)
            .unwrap()
    };
    let (ab, bc) = (edge("A"), edge("B"));
    let mut released_at = None;
    while let Some(row) = whole.step().unwrap() {
        let sizes = whole.replay_sizes();
        let settled = whole.planner.state.learned[ab] || whole.planner.state.abandoned[ab];
        assert_eq!(
            sizes[&ab] == 0,
            settled,
            "interval {}: A -> B settled {settled}, its replay {sizes:?}",
            row.interval
        );
        if settled {
            // The edge keeps the networks its policy came from.
            assert!(whole.shown_policy(Some(ab)).is_ok());
            assert!(sizes.get(&bc).is_some_and(|&n| n > 0), "{sizes:?}");
            released_at.get_or_insert(row.interval);
        }
    }
    let released_at = released_at.expect("A -> B was settled during the run");
    let whole_metrics: Vec<_> = whole.metrics.iter().map(|m| m.without_time()).collect();
    assert!(whole_metrics.len() > released_at + 1);
    // Killed one interval after the release; resumed from that checkpoint.
    {
        let mut killed = make(&b);
        while killed.step().unwrap().unwrap().interval <= released_at {}
    }
    let mut resumed = Run::open(&b).unwrap();
    assert_eq!(resumed.replay_sizes()[&ab], 0);
    while resumed.step().unwrap().is_some() {}
    let resumed_metrics: Vec<_> = resumed.metrics.iter().map(|m| m.without_time()).collect();
    assert_eq!(whole_metrics, resumed_metrics);
    std::fs::remove_dir_all(&a).ok();
    std::fs::remove_dir_all(&b).ok();
}

/// An interval whose final path policy is the previous interval's reuses that evaluation: every
/// row's whole-task success equals a fresh evaluation of the run's final policy then. NEAR
/// with success_threshold 1 can go on after its final is reached (an estimate never exceeds 1),
/// so it can have intervals in which the final policy did not change, where the reuse happens.
#[test]
fn an_unchanged_final_policy_is_not_evaluated_again_and_its_success_is_the_same() {
    let d = tmp("eval-reuse");
    let src = near_abc();
    let params = |r: &Run| {
        r.shown_policy(None).ok().and_then(|(p, what)| {
            (what == "the final path policy").then(|| {
                p.segments
                    .iter()
                    .map(|(s, h)| (s.actor.params.clone(), *h))
                    .collect::<Vec<_>>()
            })
        })
    };
    // A run stops early when its final is estimated as well as B (nothing left to improve),
    // so whether one goes on with its final policy unchanged depends on the seed: the first
    // seeds are tried until one does, every row of each checked.
    let mut unchanged = 0;
    for seed in 11..17 {
        std::fs::remove_dir_all(&d).ok();
        let task = Task::parse(Path::new("near.toml"), &src).unwrap();
        let mut info = start_info(&task);
        info.header.seed = seed;
        let mut run = Run::create(task, &src, info, &d).unwrap();
        let mut before = None;
        while let Some(row) = run.step().unwrap() {
            let now = params(&run);
            if now.is_some() && now == before {
                unchanged += 1;
            }
            let fresh = run.evaluate(5).map_or(0.0, |e| e.success_rate);
            assert_eq!(
                row.success_rate, fresh,
                "seed {seed}, interval {}",
                row.interval
            );
            before = now;
        }
        if unchanged > 0 {
            break;
        }
    }
    assert!(
        unchanged >= 1,
        "no interval of seeds 11-16 kept the previous final policy"
    );
    std::fs::remove_dir_all(&d).ok();
}
