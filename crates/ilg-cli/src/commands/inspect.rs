//! Commands that read tasks and runs: `check`, `plan`, `eval`, `table`, `plot`, `graph`,
//! `trace`, `render`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use ilg::baseline::Drawn;
use ilg::env::Env;
use ilg::env::any::AnyEnv;
use ilg::env::config::EnvSpec;
use ilg::env::gym::GymError;
use ilg::planner::{Planner, Script, ScriptRunner, TraceView};
use ilg::report::render::{MazePicture, render_svg};
use ilg::run::Run;
use ilg::run::maze_task::MazeTask;
use ilg::run::world::{TaskError, World};
use ilg::spec::{LoadError, Task};
use ilg::teacher::region::AnyTeacher;

/// `ilg check`.
pub fn check(task: &str) -> Result<ExitCode> {
    let t = Task::resolve(task)?;
    for w in &t.warnings {
        eprintln!("warning: {w}");
    }
    // A Gymnasium task: make the env once, so that the boxes are checked against its
    // observation and the layout of a Dict observation is shown (for bounds by key).
    let layout = match &t.env {
        Some(EnvSpec::Gymnasium(_)) => match World::new(&t) {
            Ok(world) => {
                // Illustrations files are read and checked by the teacher.
                let teacher = world
                    .teacher(&t, 0)
                    .with_context(|| format!("checking {task}'s illustrations files"))?;
                Some(observation_layout(&world.env) + &illustration_files(&t, &teacher))
            }
            Err(TaskError::Gym(e @ (GymError::Spawn { .. } | GymError::Gone(_)))) => {
                eprintln!("warning: the env was not made, so its observation is not checked: {e}");
                None
            }
            Err(e) => return Err(e).context(format!("checking {task} against its env")),
        },
        _ => None,
    };
    print!("ok: {}", t.summary());
    if let Some(l) = layout {
        print!("{l}");
    }
    Ok(ExitCode::SUCCESS)
}

/// `  illustrations …` lines: each vertex's own file, how many observations it gave and how
/// many a request draws (`planner.illustration_count`).
fn illustration_files(t: &Task, teacher: &AnyTeacher) -> String {
    let AnyTeacher::Box(b) = teacher else {
        return String::new();
    };
    let want = t.planner.illustration_count;
    let mut s = String::new();
    for (v, vertex) in t.ilg.vertices.iter().enumerate() {
        let (Some(file), Some(rows)) = (&vertex.illustrations, b.given_count(v)) else {
            continue;
        };
        let what = if vertex.illustrations_are_states {
            "env states"
        } else {
            "observations"
        };
        s += &format!(
            "  illustrations  {}: {rows} {what} in {}; each request draws {want} of them (planner.illustration_count)\n",
            vertex.name,
            file.display()
        );
    }
    s
}

/// `  observation …` lines: the size, and for a Dict space each key's components.
fn observation_layout(env: &AnyEnv) -> String {
    let AnyEnv::Gym(g) = env else {
        return String::new();
    };
    let mut s = format!("  observation  {} values", g.obs_dim());
    if g.obs_keys().is_empty() {
        return s + " (a Box)\n";
    }
    s += ", a Dict flattened in this order:\n";
    let mut at = 0;
    for (k, n) in g.obs_keys() {
        s += &format!("    {k:<20} {n:>3}  components {at}..{}\n", at + n);
        at += n;
    }
    s
}

/// `ilg plan`.
pub fn plan(task: &str, simulate: &Path, json: bool) -> Result<ExitCode> {
    let t = Task::resolve(task)?;
    let script = load_script(simulate, &t)?;
    let mut runner = ScriptRunner::new(&t.ilg, script);
    let mut planner = Planner::new(&t.ilg, &t.planner);
    let view = TraceView { ilg: &t.ilg };
    while let Some(rec) = planner.step(&t.ilg, &t.planner, &mut runner)? {
        if json {
            println!("{}", serde_json::to_string(rec)?);
        } else {
            print!("{}", view.record(rec));
        }
    }
    let outcome = planner.outcome(&t.ilg);
    if json {
        println!("{}", serde_json::to_string(&outcome)?);
    } else {
        print!("{}", view.outcome(&outcome, t.planner.success_threshold));
    }
    Ok(ExitCode::SUCCESS)
}

/// `ilg table`.
pub fn table(runs: &[PathBuf]) -> Result<ExitCode> {
    let (dirs, not_started) = expand_sweeps(runs)?;
    let rows = dirs
        .iter()
        .map(|d| {
            ilg::report::table::summarise(d).with_context(|| format!("reading run {}", d.display()))
        })
        .collect::<Result<Vec<_>>>()?;
    if !rows.is_empty() {
        print!("{}", ilg::report::table::markdown(&rows));
    }
    if !not_started.is_empty() {
        let names: Vec<String> = not_started
            .iter()
            .map(|d| d.display().to_string())
            .collect();
        println!(
            "\nnot started ({} of the sweep's runs): {}",
            names.len(),
            names.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Run directories with sweep directories replaced by their runs, in the plan's order: those
/// started (they have a run.json), and those not started yet.
fn expand_sweeps(runs: &[PathBuf]) -> Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let (mut started, mut not_started) = (Vec::new(), Vec::new());
    for d in runs {
        match super::sweep::plan_of(d)? {
            Some(plan) => {
                for r in &plan.runs {
                    let rd = d.join(&r.name);
                    if rd.join("run.json").exists() {
                        started.push(rd);
                    } else {
                        not_started.push(rd);
                    }
                }
            }
            None => started.push(d.clone()),
        }
    }
    Ok((started, not_started))
}

/// `ilg graph`.
pub fn graph(run: &Path, output: Option<PathBuf>) -> Result<ExitCode> {
    let r = Run::peek(run)?;
    let title = format!(
        "{} seed {}: the ILG after {} intervals",
        r.task.name,
        r.info.header.seed,
        r.planner.trace.len()
    );
    let svg = ilg::report::plot::graph_svg(&r.task.ilg, &r.planner, &title)?;
    let out = output.unwrap_or_else(|| run.join("graph.svg"));
    refuse_run_file(&out)?;
    ilg::run::write_atomic(&out, svg.as_bytes())?;
    println!("wrote {}", out.display());
    Ok(ExitCode::SUCCESS)
}

/// `ilg trace`: the run's planner trace as `ilg plan` prints a dry run's, then its outcome.
pub fn trace(run: &Path, brief: bool) -> Result<ExitCode> {
    print!("{}", ilg::run::read_trace(run)?.text(run, brief));
    Ok(ExitCode::SUCCESS)
}

/// `ilg eval`: the final path policy's whole-task success and per-landmark reach rates.
pub(crate) fn eval(dir: &Path, episodes: usize) -> Result<ExitCode> {
    anyhow::ensure!(episodes >= 1, "--episodes must be at least 1, got 0");
    // A baseline run (BC, Diffusion Policy, HRM): its saved policy.
    if let Some((task, r)) = ilg::baseline::evaluate_saved_baseline(dir, episodes)? {
        print_success(dir, &r);
        for (v, x) in &r.reach {
            println!("  reach {:>10} {x:.3}", task.ilg.name(*v));
        }
        ilg::run::write_atomic(&dir.join("eval.json"), &serde_json::to_vec_pretty(&r)?)?;
        return Ok(ExitCode::SUCCESS);
    }
    // A finished run: its saved final policy (policy.safetensors); else the latest checkpoint's.
    let evaluated = match ilg::run::evaluate_saved(dir, episodes)? {
        Some(done) => Some(done),
        None => {
            let run = Run::open(dir)?;
            run.evaluate(episodes).map(|r| (run.task.ilg.clone(), r))
        }
    };
    let Some((g, result)) = evaluated else {
        println!(
            "{}: no final landmark has been reached yet: success 0",
            dir.display()
        );
        return Ok(ExitCode::SUCCESS);
    };
    print_success(dir, &result);
    for (v, r) in &result.reach {
        println!("  reach {:>10} {r:.3}", g.name(*v));
    }
    for e in &result.segment_ends {
        println!(
            "  in {:>10} at the end of its segment (step {}): {:.3}",
            g.name(e.vertex),
            e.step,
            e.in_it
        );
    }
    if let Some(a) = result.at_horizon {
        println!(
            "  in a final landmark at the path policy's horizon (step {}, what an estimate asks): {:.3}",
            a.step, a.in_final
        );
    }
    let json = serde_json::to_vec_pretty(&result)?;
    ilg::run::write_atomic(&dir.join("eval.json"), &json)?;
    Ok(ExitCode::SUCCESS)
}

/// `ilg eval`'s first line: the success rate, over how many rollouts of how many steps, and
/// the 95% interval those rollouts leave for the policy's true rate.
fn print_success(dir: &Path, r: &ilg::run::eval::EvalResult) {
    println!(
        "{}: whole-task any-time success {:.3} over {} rollouts of {} steps ({})",
        dir.display(),
        r.success_rate,
        r.episodes,
        r.horizon,
        super::interval95(r.success_rate, r.episodes)
    );
}

/// `ilg plot`: learning curves of runs of any kind, grouped by configuration.
pub(crate) fn plot(
    runs: &[PathBuf],
    output: &Path,
    title: Option<&str>,
    metric: Option<&str>,
) -> Result<ExitCode> {
    // A sweep directory stands for the runs it has started; of those, an offline method's
    // (BC, Diffusion Policy) that has not finished has nothing to draw yet and is left out.
    let (dirs, _) = expand_sweeps(runs)?;
    let in_sweep = |d: &Path| !runs.iter().any(|r| r == d);
    let mut curves = Vec::new();
    for d in &dirs {
        let offline = matches!(
            ilg::run::RunKind::read(d).map(|k| k.0),
            Ok(ilg::run::RunKind::Bc | ilg::run::RunKind::Diffusion)
        );
        if in_sweep(d) && offline && (metric.is_some() || !d.join("result.json").exists()) {
            let why = if metric.is_some() {
                "trains offline: no metrics over env steps"
            } else {
                "trains offline; not finished"
            };
            println!("left out {} ({why})", d.display());
            continue;
        }
        let curve = match metric {
            None => ilg::report::plot::run_curve(d),
            Some(m) => ilg::report::plot::run_metric_curve(d, m),
        };
        curves.push(curve.with_context(|| format!("reading run {}", d.display()))?);
    }
    anyhow::ensure!(!curves.is_empty(), "no run to draw yet");
    let drawn = curves.len();
    let (groups, tasks) = ilg::report::plot::group_curves(curves);
    let title = title.map_or_else(
        || {
            format!(
                "{}: {}",
                metric.unwrap_or("Whole-task success"),
                tasks.join(", ")
            )
        },
        str::to_string,
    );
    let y = match metric {
        None => ilg::report::plot::YAxis::success(),
        Some(m) => ilg::report::plot::YAxis::column(m, &groups),
    };
    let svg = ilg::report::plot::curves_svg_on(&groups, &title, &y)?;
    refuse_run_file(output)?;
    ilg::run::write_atomic(output, svg.as_bytes())?;
    println!(
        "wrote {} ({} runs in {} groups)",
        output.display(),
        drawn,
        groups.len()
    );
    Ok(ExitCode::SUCCESS)
}

/// `ilg render`: a maze task (or a run's) with trajectories, as SVG.
pub(crate) fn render(
    task: &str,
    output: &Path,
    rollouts: Option<&Path>,
    demos: u64,
    policy_rollouts: u64,
    edge: Option<&str>,
) -> Result<ExitCode> {
    let is_run = Path::new(task).join("run.json").exists();
    let stack_task = if is_run {
        None
    } else {
        Task::resolve(task).ok()
    };
    anyhow::ensure!(
        edge.is_none() || is_run,
        "--edge draws an edge of an ILG-Learn run: give its run directory, not a task"
    );
    let is_stack = |t: &Task| matches!(t.env, Some(ilg::env::config::EnvSpec::RobosuiteStack(_)));
    if let Some(t) = stack_task.filter(is_stack) {
        return stack_render(&t, None, output);
    }
    if is_run
        && let Ok(r) = Run::open(Path::new(task))
        && is_stack(&r.task)
    {
        // Without Stack support stack_render says so before anything is picked.
        #[cfg(feature = "stack")]
        let (policy, what) = shown_policy(&r, edge)?;
        #[cfg(feature = "stack")]
        let drawn = r.stack_rollout(&policy).map(|x| (x, what.as_str()));
        #[cfg(not(feature = "stack"))]
        let drawn = Some(((), ""));
        return stack_render(&r.task.clone(), drawn, output);
    }
    let baseline = if is_run {
        ilg::baseline::baseline_rollouts(Path::new(task), policy_rollouts)?
    } else {
        None
    };
    anyhow::ensure!(
        edge.is_none() || baseline.is_none(),
        "--edge draws an edge of an ILG-Learn run; {task} is a baseline run"
    );
    let mut paths: Vec<Vec<[f64; 2]>> = Vec::new();
    let mut run = None;
    let t = match baseline {
        Some((t, Drawn::Positions(p))) => {
            paths.extend(p);
            t
        }
        #[cfg(feature = "stack")]
        Some((t, Drawn::Stack(r))) => {
            return stack_render(&t, Some((r, "the run's saved policy")), output);
        }
        None if is_run => {
            let r = Run::open(Path::new(task))?;
            // A run that has trained an edge has something to draw, final or not.
            if edge.is_some() || !r.planner.trace.is_empty() {
                let (policy, what) = shown_policy(&r, edge)?;
                let drawn = r.policy_rollouts(&policy, policy_rollouts);
                println!("drawing {} rollouts of {what}", drawn.len());
                paths.extend(drawn);
            }
            let t = r.task.clone();
            run = Some(r);
            t
        }
        None => Task::resolve(task)?,
    };
    let (pic, mut mt, xy) = match &t.env {
        Some(EnvSpec::PointMaze(_)) => {
            let mt = MazeTask::new(&t)?;
            (MazePicture::of_maze_task(&mt), Some(mt), 0)
        }
        Some(EnvSpec::Gymnasium(g)) => {
            let built;
            let world = match &run {
                Some(r) => r.world(),
                None => {
                    built = World::new(&t)?;
                    &built
                }
            };
            let AnyEnv::Gym(env) = &world.env else {
                unreachable!("invariant: a Gymnasium task's world holds a Gymnasium env")
            };
            let grid = env.maze_grid().with_context(|| {
                format!(
                    "ilg render draws mazes; \"{}\" runs {}, which is not a Gymnasium-Robotics \
                     maze (ilg plot and ilg graph draw any run)",
                    t.name, g.id
                )
            })?;
            let xy = world.position_offset();
            (
                MazePicture::of_gym_maze(&grid, &world.regions, xy),
                None,
                xy,
            )
        }
        _ => anyhow::bail!(
            "ilg render draws maze tasks; \"{}\" is not one (ilg plot and ilg graph draw any run)",
            t.name
        ),
    };
    if let Some(file) = rollouts {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read rollouts {}", file.display()))?;
        let raw: Vec<Vec<Vec<f64>>> = serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: expected a list of rollouts, each a list of observations",
                file.display()
            )
        })?;
        for (k, r) in raw.iter().enumerate() {
            let mut path = Vec::with_capacity(r.len());
            for (t, o) in r.iter().enumerate() {
                anyhow::ensure!(
                    o.len() >= xy + 2,
                    "{}: rollout {k}, step {t} has {} components, need (x, y) at {xy}..{}",
                    file.display(),
                    o.len(),
                    xy + 2
                );
                path.push([o[xy], o[xy + 1]]);
            }
            paths.push(path);
        }
    }
    match &mut mt {
        Some(mt) => {
            let demo = mt.demonstrator();
            for seed in 0..demos {
                let d = demo.run(&mut mt.env, seed, mt.horizon);
                paths.push(d.obs.iter().map(|o| [o[0], o[1]]).collect());
            }
        }
        None => anyhow::ensure!(
            demos == 0,
            "--demos: \"{}\" has no scripted demonstrator (the built-in mazes have)",
            t.name
        ),
    }
    let svg = render_svg(&t, &pic, &paths)?;
    refuse_run_file(output)?;
    ilg::run::write_atomic(output, svg.as_bytes())?;
    println!("wrote {} ({} trajectories)", output.display(), paths.len());
    Ok(ExitCode::SUCCESS)
}

/// The path policy of run `r` that `ilg render` draws: through `edge` ("FROM -> TO", as
/// metrics.csv names it) if given, else the final one or the last interval's edge.
fn shown_policy(
    r: &Run,
    edge: Option<&str>,
) -> Result<(
    ilg::planner::PathPolicy<ilg::learn::edge::RcePolicy>,
    String,
)> {
    let g = &r.task.ilg;
    let id = match edge {
        None => None,
        Some(e) => {
            let found = e
                .split_once("->")
                .and_then(|(a, b)| g.edge_id(a.trim(), b.trim()));
            let Some(id) = found else {
                let all: Vec<String> = (0..g.edges.len()).map(|k| g.edge_label(k)).collect();
                anyhow::bail!(
                    "--edge {e:?}: no such edge in {}; its edges: {}",
                    r.task.name,
                    all.join(", ")
                );
            };
            Some(id)
        }
    };
    r.shown_policy(id)
        .map_err(|e| anyhow::anyhow!("{}: {e}: nothing to draw", r.dir.display()))
}

#[cfg(not(feature = "stack"))]
fn stack_render(t: &Task, _drawn: Option<((), &str)>, _output: &Path) -> Result<ExitCode> {
    anyhow::bail!(
        "\"{}\" is a Stack task, and this ilg was built without Stack support: run scripts/setup-stack, then use target/release/ilg",
        t.name
    )
}

/// A Stack rollout as a strip of frames (front camera above, outward camera below), each
/// labelled with its step and the landmarks that hold there: `drawn` (a run's final or saved
/// policy), or else the scripted demonstrator.
#[cfg(feature = "stack")]
fn stack_render(
    t: &Task,
    drawn: Option<(ilg::env::stack::StackRollout, &str)>,
    output: &Path,
) -> Result<ExitCode> {
    use ilg::run::world::World;
    let world = World::new(t)?;
    let ilg::env::any::AnyEnv::Stack(env) = &world.env else {
        unreachable!("invariant: a Stack task's world holds the Stack env")
    };
    let mut env = (**env).clone();
    let (rollout, what) = match drawn {
        Some(d) => d,
        None => {
            let top = world.route[1..]
                .iter()
                .find_map(|&v| match world.regions[v] {
                    Some(ilg::teacher::region::Region::Grasp { cube, .. }) => Some(cube),
                    _ => None,
                })
                .unwrap_or(0);
            let steps = world.horizon.max(ilg::teacher::stack::DEMO_STEPS);
            (env.record_demo(0, top, steps), "the scripted demonstrator")
        }
    };
    let names: Vec<&str> = t.ilg.vertices.iter().map(|v| v.name.as_str()).collect();
    let labels_at = |k: usize| {
        let mut v = [0.0; ilg::env::cubes::Truth::DIM];
        rollout.truth[k].write(&mut v);
        let held: Vec<&str> = world
            .regions
            .iter()
            .enumerate()
            .filter(|(_, r)| r.as_ref().is_some_and(|r| r.contains(&[], &v)))
            .map(|(i, _)| names[i])
            .collect();
        held.join(", ")
    };
    let n = rollout.qpos.len();
    let mut frames: Vec<usize> = (0..8).map(|k| k * (n - 1) / 7).collect();
    // The first step each landmark holds, so the picture shows it.
    let mut prev = String::new();
    for k in 0..n {
        let l = labels_at(k);
        if l != prev && !l.is_empty() {
            frames.push(k);
        }
        prev = l;
    }
    frames.sort_unstable();
    frames.dedup();
    let labels: Vec<String> = frames.iter().map(|&k| labels_at(k)).collect();
    let (py, vars) = ilg::env::stack::python().context(
        "no robosuite Python for pictures: run scripts/setup-stack or set ILG_STACK_PYTHON",
    )?;
    let states = std::env::temp_dir().join(format!("ilg-strip-{}.json", std::process::id()));
    std::fs::write(
        &states,
        serde_json::json!({"qpos": rollout.qpos, "frames": frames, "labels": labels}).to_string(),
    )?;
    refuse_run_file(output)?;
    let script = ilg_stack_script()?;
    let model = ilg::env::stack::default_model_path().context("no Stack model")?;
    let out = std::process::Command::new(&py)
        .arg(&script)
        .arg("strip")
        .arg(&model)
        .arg(&states)
        .arg(output)
        .envs(vars)
        .output()
        .with_context(|| format!("cannot run {}", py.display()))?;
    std::fs::remove_file(&states).ok();
    anyhow::ensure!(
        out.status.success(),
        "rendering failed: {}",
        String::from_utf8_lossy(&out.stderr)
            .lines()
            .last()
            .unwrap_or("")
    );
    println!(
        "wrote {} ({} frames of {} over {} steps)",
        output.display(),
        frames.len(),
        what,
        n - 1
    );
    Ok(ExitCode::SUCCESS)
}

/// The renderer script, python/ilg_stack.py, from the source tree this ilg was built in.
#[cfg(feature = "stack")]
fn ilg_stack_script() -> Result<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../python/ilg_stack.py");
    anyhow::ensure!(p.is_file(), "{} is missing", p.display());
    Ok(p)
}

/// Reads a dry-run script for `task`.
pub(crate) fn load_script(path: &Path, task: &Task) -> Result<Script> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read script {}", path.display()))?;
    Script::parse(path, &text, &task.ilg).map_err(|e| LoadError::Invalid(e).into())
}

/// The files a run directory keeps its record in: a picture must not overwrite them.
const RUN_FILES: &[&str] = &[
    "run.json",
    "task.toml",
    "metrics.csv",
    "metrics.jsonl",
    "trace.jsonl",
    "teacher.jsonl",
    "result.json",
    "eval.json",
    "policy.safetensors",
];

/// Refuses an output path that is one of a run directory's own files.
fn refuse_run_file(out: &Path) -> Result<()> {
    let name = out.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    anyhow::ensure!(
        !(RUN_FILES.contains(&name) && dir.join("run.json").is_file()),
        "{} is a file of the run directory {}: write the picture elsewhere (e.g. -o {}/curves.svg)",
        out.display(),
        dir.display(),
        dir.display()
    );
    Ok(())
}
