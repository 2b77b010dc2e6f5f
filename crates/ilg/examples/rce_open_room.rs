//! RCE alone in a single open room: 10 illustrations of a disk 2 m from the start; one
//! learning interval of 50k env steps through the planner's machinery, then 100 greedy
//! rollouts judged any-time on the disk.
//! `cargo run --release --example rce_open_room -- SEED [TRAIN_STEPS]`

use ilg::env::Env;
use ilg::learn::edge::RceEdgeLearner;
use ilg::planner::{EnvRunner, Planner, Policy};
use ilg::run::maze_task::MazeTask;
use ilg::spec::Task;
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let steps: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(50_000);
    let wall = "############";
    let free = "#..........#";
    let rows: Vec<String> = (0..12)
        .map(|i| if i == 0 || i == 11 { wall } else { free })
        .map(|r| format!("\"{r}\""))
        .collect();
    // Start: cell (6, 2) at s = 0.6 is (-2.1, -0.3); the disk is 2 m to its right.
    let src = format!(
        "name = \"open-room\"\n[env.point-maze]\nlayout = {{ map = [{}] }}\nmaze_size_scaling = 0.6\nstart = {{ cell = [6, 2] }}\n\
         [ilg]\nsource = \"S\"\n[[ilg.vertex]]\nname = \"S\"\nlandmark = {{ cell = [6, 2] }}\n\
         [[ilg.vertex]]\nname = \"D\"\nlandmark = {{ disk = {{ center = [-0.1, -0.3], radius = 0.5 }} }}\n\
         [[ilg.edge]]\nfrom = \"S\"\nto = \"D\"\n\
         [planner]\nepisode_length = 200\ninterval_length = {steps}\nintervals_limit = 1\nestimation_queries = 30\n",
        rows.join(", ")
    );
    let task = Task::parse(Path::new("open-room.toml"), &src).expect("valid task");
    let mt = MazeTask::new(&task).expect("maze");
    let teacher = mt.teacher(&task, seed).expect("teacher");
    let learner = RceEdgeLearner::new(task.learner.clone(), seed);
    let mut runner = EnvRunner::new(&task.ilg, mt.env.clone(), learner, teacher, seed);
    let mut planner = Planner::new(&task.ilg, &task.planner);
    let t = Instant::now();
    let rec = planner
        .step(&task.ilg, &task.planner, &mut runner)
        .expect("trains")
        .expect("one interval")
        .clone();
    let secs = t.elapsed().as_secs_f64();
    let policy = runner.learner.edges[&0].ac.actor.clone();
    let policy = ilg::learn::edge::RcePolicy::new(policy);
    let disk = mt.disks[1].expect("disk");
    let mut env = mt.env.clone();
    let (mut obs, mut a) = ([0.0; 4], [0.0; 2]);
    let mut reached = 0;
    for k in 0..100u64 {
        env.reset(1_000_000 + k, &mut obs);
        let mut hit = disk.contains(&obs);
        for _ in 0..200 {
            policy.act(&obs, &mut a);
            env.step(&a, &mut obs);
            hit |= disk.contains(&obs);
        }
        reached += hit as u32;
    }
    let st = &runner.learner.edges[&0];
    println!(
        "seed {seed}: train steps {} (updates {}), estimate {:?}, greedy any-time success {reached}/100, \
         env steps incl. estimation {}, {secs:.0} s ({:.0} updates/s)",
        st.steps,
        st.updates,
        rec.estimate,
        rec.total_steps,
        st.updates as f64 / secs
    );
}
