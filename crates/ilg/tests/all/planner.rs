//! The planner (Algorithms 1–3, `planner.md`) on scripted and exact estimates.

use ilg::graph::{EdgeId, Ilg};
use ilg::planner::{
    Budget, IntervalResult, IntervalRunner, PlanError, Planner, PlannerConfig, PlannerState,
    Script, ScriptRunner, StepCounts, StopReason,
};
use ilg::spec::Task;
use std::path::Path;

/// A task with the given vertices and edges (and optional explicit finals), no env.
fn graph(vertices: &[&str], edges: &[(&str, &str)], finals: Option<&[&str]>) -> Task {
    let mut s = format!("name = \"t\"\n[ilg]\nsource = \"{}\"\n", vertices[0]);
    if let Some(f) = finals {
        let f: Vec<String> = f.iter().map(|x| format!("\"{x}\"")).collect();
        s += &format!("finals = [{}]\n", f.join(", "));
    }
    for v in vertices {
        s += &format!("[[ilg.vertex]]\nname = \"{v}\"\n");
    }
    for (a, b) in edges {
        s += &format!("[[ilg.edge]]\nfrom = \"{a}\"\nto = \"{b}\"\n");
    }
    Task::parse(Path::new("t.toml"), &s).expect("valid test graph")
}

/// Each edge succeeds with a fixed probability q; the estimate of a path is exactly the
/// product of q along it (what a perfect estimator of independent edges would return).
struct ExactRunner {
    q: Vec<f64>,
}

impl IntervalRunner for ExactRunner {
    fn run_interval(
        &mut self,
        ilg: &Ilg,
        _: &PlannerConfig,
        state: &PlannerState,
        edge: EdgeId,
        _: &mut Budget,
    ) -> Result<IntervalResult, PlanError> {
        let prefix: f64 = state.path[ilg.edges[edge].from]
            .as_ref()
            .expect("edges are trained out of vertices with a path")
            .iter()
            .map(|&e| self.q[e])
            .product();
        Ok(IntervalResult {
            estimate: Some(prefix * self.q[edge]),
            horizon: 10,
            steps: StepCounts::default(),
        })
    }
    fn adopt(&mut self, _: &Ilg, _: EdgeId, _: usize) {}
}

fn exact_run(task: &Task, cfg: &PlannerConfig, q: &[(&str, &str, f64)]) -> (Planner, Vec<String>) {
    let g = &task.ilg;
    let mut qs = vec![f64::NAN; g.edges.len()];
    for (a, b, p) in q {
        qs[g.edge_id(a, b).expect("edge")] = *p;
    }
    assert!(qs.iter().all(|p| !p.is_nan()), "every edge has a q");
    let mut runner = ExactRunner { q: qs };
    let mut planner = Planner::new(g, cfg);
    planner.run(g, cfg, &mut runner).expect("runs");
    let order = planner.trace.iter().map(|r| g.edge_label(r.edge)).collect();
    (planner, order)
}

fn names(task: &Task, path: &[EdgeId]) -> Vec<String> {
    ilg::planner::path_vertices(&task.ilg, path)
        .into_iter()
        .map(|v| task.ilg.name(v).to_string())
        .collect()
}

/// The StackChoice-Outwardview task, the scripted runner of the paper's Figure 4, a fresh planner.
fn figure4() -> (Task, ScriptRunner, Planner) {
    let task = Task::resolve("stack-choice-outwardview").expect("built-in");
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/stack-choice-figure4.script.toml"
    );
    let text = std::fs::read_to_string(path).expect("script");
    let script = Script::parse(Path::new(path), &text, &task.ilg).expect("valid script");
    let runner = ScriptRunner::new(&task.ilg, script);
    let planner = Planner::new(&task.ilg, &task.planner);
    (task, runner, planner)
}

#[test]
fn figure4_stack_choice_trace() {
    // planner.md §3: the StackChoice-Outwardview run of the paper's Figure 4.
    let (task, mut runner, mut planner) = figure4();
    let out = planner
        .run(&task.ilg, &task.planner, &mut runner)
        .expect("runs");
    let order: Vec<String> = planner
        .trace
        .iter()
        .map(|r| task.ilg.edge_label(r.edge))
        .collect();
    let (sa, sb, ast) = ("start -> grasp A", "start -> grasp B", "grasp A -> stack");
    assert_eq!(order, vec![sa, sb, sa, sb, sa, ast, ast, ast]);
    let g = &task.ilg;
    let stack = g.vertex_id("stack").expect("stack");
    assert_eq!(
        out.stop,
        StopReason::FinalReached {
            vertex: stack,
            reach: 0.86
        }
    );
    assert_eq!(out.final_vertex, Some(stack));
    assert_eq!(
        names(&task, out.path.as_ref().expect("path")),
        ["start", "grasp A", "stack"]
    );
    // Interval 6 compares (start, grasp B) at 101 - 2 - 3 and (grasp A, stack) at 101 - 0 - 0:
    // best_ext is the best reach of the frontier's targets.
    let six = &planner.trace[5];
    assert_eq!(
        six.scores,
        vec![
            (g.edge_id("start", "grasp B").unwrap(), 96.0),
            (g.edge_id("grasp A", "stack").unwrap(), 101.0)
        ]
    );
    // Steps: 8 intervals of 100k edge steps; the last three behind the 80-step grasp-A prefix.
    assert_eq!(out.steps.edge, 800_000);
    assert_eq!(out.steps.prefix, 3 * 1250 * 80);
    assert_eq!(out.steps.estimation, 5 * 30 * 80 + 3 * 30 * 160);
}

#[test]
fn intervals_limit_one_with_exact_estimates_finds_the_most_probable_path() {
    let task = graph(
        &["S", "A", "B", "C", "G"],
        &[
            ("S", "A"),
            ("S", "B"),
            ("A", "C"),
            ("B", "C"),
            ("A", "G"),
            ("B", "G"),
            ("C", "G"),
        ],
        None,
    );
    let q = [
        ("S", "A", 0.9),
        ("S", "B", 0.5),
        ("A", "C", 0.5),
        ("B", "C", 0.95),
        ("A", "G", 0.3),
        ("B", "G", 0.4),
        ("C", "G", 0.9),
    ];
    let cfg = PlannerConfig {
        intervals_limit: 1,
        success_threshold: 1.0,
        ..PlannerConfig::default()
    };
    let (planner, order) = exact_run(&task, &cfg, &q);
    let out = planner.outcome(&task.ilg);
    // Brute force over every source→final path.
    let (paths, _) = task.ilg.source_final_paths(100);
    let prob = |p: &Vec<usize>| -> f64 {
        p.windows(2)
            .map(|w| {
                let (a, b) = (task.ilg.name(w[0]), task.ilg.name(w[1]));
                q.iter().find(|x| x.0 == a && x.1 == b).unwrap().2
            })
            .product()
    };
    let best = paths
        .iter()
        .max_by(|a, b| prob(a).total_cmp(&prob(b)))
        .unwrap();
    let best: Vec<&str> = best.iter().map(|&v| task.ilg.name(v)).collect();
    assert_eq!(best, ["S", "B", "C", "G"]);
    assert_eq!(names(&task, out.path.as_ref().unwrap()), best);
    assert!((out.reach - 0.5 * 0.95 * 0.9).abs() < 1e-12);
    assert_eq!(out.stop, StopReason::FrontierEmpty);
    // Best-first with anticipation: A's edge to the final first, then B, then the rest; every
    // edge exactly once (intervals_limit 1).
    assert_eq!(
        order,
        [
            "S -> A", "A -> G", "S -> B", "B -> G", "A -> C", "B -> C", "C -> G"
        ]
    );
}

#[test]
fn an_edge_into_a_vertex_already_reached_better_is_abandoned() {
    let task = graph(
        &["S", "A", "B", "G"],
        &[("S", "A"), ("S", "B"), ("A", "G"), ("B", "G")],
        None,
    );
    let cfg = PlannerConfig {
        intervals_limit: 1,
        success_threshold: 1.0,
        ..PlannerConfig::default()
    };
    let q = [
        ("S", "A", 0.9),
        ("S", "B", 0.5),
        ("A", "G", 0.9),
        ("B", "G", 1.0),
    ];
    let (planner, order) = exact_run(&task, &cfg, &q);
    assert_eq!(order, ["S -> A", "A -> G", "S -> B"]);
    let bg = task.ilg.edge_id("B", "G").unwrap();
    assert!(
        planner.state.abandoned[bg],
        "reach[G] = 0.81 ≥ reach[B] = 0.5"
    );
    assert_eq!(planner.state.intervals[bg], 0, "never trained");
    let out = planner.outcome(&task.ilg);
    assert_eq!(names(&task, out.path.as_ref().unwrap()), ["S", "A", "G"]);
    assert_eq!(out.stop, StopReason::FrontierEmpty);
}

#[test]
fn cycles_with_an_explicit_final_do_not_stall() {
    // The Maze4x4-Fine shape: 16 rooms, edges both ways, the goal named final (it has out-edges).
    let task = Task::resolve("maze4x4-fine").expect("built-in");
    let g = &task.ilg;
    let room = |v: usize| -> (i32, i32) {
        match g.name(v) {
            "S" => (3, 0),
            "G" => (0, 3),
            n => (n[1..2].parse().unwrap(), n[3..4].parse().unwrap()),
        }
    };
    // Moves up or right (towards the goal) are easy, the others hard.
    let q: Vec<(String, String, f64)> = g
        .edges
        .iter()
        .map(|e| {
            let ((r0, c0), (r1, c1)) = (room(e.from), room(e.to));
            let towards = r1 < r0 || c1 > c0;
            (
                g.name(e.from).into(),
                g.name(e.to).into(),
                if towards { 0.98 } else { 0.6 },
            )
        })
        .collect();
    let q: Vec<(&str, &str, f64)> = q
        .iter()
        .map(|(a, b, p)| (a.as_str(), b.as_str(), *p))
        .collect();
    let (planner, order) = exact_run(&task, &task.planner, &q);
    let out = planner.outcome(g);
    let goal = g.vertex_id("G").unwrap();
    assert!(
        matches!(out.stop, StopReason::FinalReached { vertex, .. } if vertex == goal),
        "{:?}",
        out.stop
    );
    let path = out.path.as_ref().unwrap();
    assert_eq!(path.len(), 6, "a shortest route: {:?}", names(&task, path));
    assert!((out.reach - 0.98f64.powi(6)).abs() < 1e-12);
    // Edges back towards explored rooms were abandoned, not trained.
    let first = g.edges[path[0]];
    let back = g.edge_id(g.name(first.to), "S").unwrap();
    assert!(planner.state.abandoned[back], "{order:?}");
    assert_eq!(planner.state.intervals[back], 0);
    assert!(
        order.len() < g.edges.len(),
        "best-first: {} intervals for 48 edges",
        order.len()
    );
}

#[test]
fn a_path_estimate_above_its_prefix_still_lets_the_search_go_on() {
    // S -> A is hard (0.5, frozen at the limit of 2 intervals), but A -> B's policy reaches B
    // even from where the prefix fails: its path estimate 0.7 beats reach[A] = 0.5.
    let task = graph(
        &["S", "A", "B", "G"],
        &[("S", "A"), ("A", "B"), ("B", "G")],
        None,
    );
    let cfg = PlannerConfig {
        intervals_limit: 2,
        ..PlannerConfig::default()
    };
    let script = "[[edge]]\nfrom = \"S\"\nto = \"A\"\nestimates = [0.5]\n\
                  [[edge]]\nfrom = \"A\"\nto = \"B\"\nestimates = [0.7]\n\
                  [[edge]]\nfrom = \"B\"\nto = \"G\"\nestimates = [0.9]\n";
    let script = Script::parse(Path::new("s.toml"), script, &task.ilg).unwrap();
    let mut runner = ScriptRunner::new(&task.ilg, script);
    let mut planner = Planner::new(&task.ilg, &cfg);
    let out = planner.run(&task.ilg, &cfg, &mut runner).unwrap();
    let order: Vec<String> = planner
        .trace
        .iter()
        .map(|r| task.ilg.edge_label(r.edge))
        .collect();
    assert_eq!(order, ["S -> A", "S -> A", "A -> B", "B -> G"]);
    let ab = task.ilg.edge_id("A", "B").unwrap();
    assert!(planner.state.learned[ab] && !planner.state.abandoned[ab]);
    assert_eq!(
        names(&task, out.path.as_ref().unwrap()),
        ["S", "A", "B", "G"]
    );
    assert!(matches!(out.stop, StopReason::FinalReached { reach, .. } if reach == 0.9));
}

#[test]
fn the_budget_running_out_mid_interval_stops_the_run() {
    let task = Task::resolve("stack-choice-outwardview").expect("built-in");
    // Two full intervals (102,400 steps each) and a third cut after 50,000 steps.
    let cfg = PlannerConfig {
        budget_steps: 2 * 102_400 + 50_000,
        ..task.planner.clone()
    };
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/stack-choice-figure4.script.toml"
    ))
    .unwrap();
    let script = Script::parse(Path::new("s"), &text, &task.ilg).unwrap();
    let mut runner = ScriptRunner::new(&task.ilg, script);
    let mut planner = Planner::new(&task.ilg, &cfg);
    let out = planner.run(&task.ilg, &cfg, &mut runner).unwrap();
    assert_eq!(out.stop, StopReason::BudgetExhausted);
    assert_eq!(planner.trace.len(), 3);
    let last = planner.trace.last().unwrap();
    assert_eq!(last.estimate, None, "a cut interval is not estimated");
    assert_eq!(last.steps.edge, 50_000);
    assert_eq!(last.steps.estimation, 0);
    assert_eq!(
        out.steps.total(),
        cfg.budget_steps,
        "every step of the budget, no more"
    );
    assert_eq!(
        planner.state.intervals.iter().sum::<u32>(),
        2,
        "only estimated intervals count"
    );
    assert_eq!(out.path, None);
}

#[test]
fn planner_state_round_trips_through_json() {
    let task = Task::resolve("stack-choice-outwardview").expect("built-in");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/stack-choice-figure4.script.toml"
    ))
    .unwrap();
    let script = Script::parse(Path::new("s"), &text, &task.ilg).unwrap();
    let mut runner = ScriptRunner::new(&task.ilg, script);
    let mut planner = Planner::new(&task.ilg, &task.planner);
    for _ in 0..4 {
        planner.step(&task.ilg, &task.planner, &mut runner).unwrap();
    }
    let json = serde_json::to_string(&planner).unwrap();
    let back: Planner = serde_json::from_str(&json).unwrap();
    assert_eq!(back, planner);
}

/// A planner read back from a checkpoint is checked against the graph: the Figure 4 run's
/// planner passes; with a path naming a missing edge, a path that is no chain from the source,
/// an estimate above 1, a wrong-length vector or a trace record naming a missing edge, it is an
/// error (not an index panic when the run goes on).
#[test]
fn a_damaged_planner_state_is_refused_against_the_graph() {
    let (task, mut runner, mut planner) = figure4();
    planner
        .run(&task.ilg, &task.planner, &mut runner)
        .expect("runs");
    let g = &task.ilg;
    planner.check(g).unwrap();
    let stack = g.vertex_id("stack").unwrap();
    type Damage = Box<dyn Fn(&mut Planner)>;
    let damage: [(&str, Damage); 5] = [
        (
            "not a chain",
            Box::new(move |p| p.state.path[stack] = Some(vec![usize::MAX])),
        ),
        (
            "ends at vertex",
            Box::new(move |p| p.state.path[stack] = Some(vec![])),
        ),
        ("outside [0, 1]", Box::new(|p| p.state.reach[0] = 7.0)),
        (
            "entries for a graph",
            Box::new(|p| p.state.learned.pop().map(|_| ()).unwrap()),
        ),
        (
            "names edges or vertices",
            Box::new(|p| p.trace[0].edge = 1 << 40),
        ),
    ];
    for (want, hurt) in damage {
        let mut p = planner.clone();
        hurt(&mut p);
        let e = p.check(g).unwrap_err();
        assert!(e.contains(want), "{want}: {e}");
    }
}
