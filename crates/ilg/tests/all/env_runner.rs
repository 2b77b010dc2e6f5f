//! The real interval runner on a toy 1-D world: prefix start states, horizons from entry
//! steps (App. D.1), step accounting, teacher counts, the budget, determinism.

use ilg::env::{Env, Outcome};
use ilg::graph::{EdgeId, VertexId};
use ilg::planner::{EdgeLearner, EnvRunner, IntervalJob, LearnError, Planner, Policy, StopReason};
use ilg::spec::Task;
use ilg::teacher::{Rollout, Teacher, TeacherError, TeacherEvent, Verdict};
use std::path::Path;

/// x on a line; each step moves by 0.1 · clip(a, −1, 1); resets near 0.
#[derive(Clone)]
struct Line {
    x: f64,
}

impl Env for Line {
    fn obs_dim(&self) -> usize {
        1
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        self.x = (seed % 1000) as f64 / 1000.0 * 0.1 - 0.05;
        obs[0] = self.x;
    }
    fn step(&mut self, a: &[f64], obs: &mut [f64]) -> Outcome {
        self.x += 0.1 * a[0].clamp(-1.0, 1.0);
        obs[0] = self.x;
        Outcome::default()
    }
}

/// Vertex i is the interval |x − i| ≤ 0.3.
struct LineTeacher;

impl Teacher for LineTeacher {
    fn request_illustration(
        &mut self,
        v: VertexId,
        _: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        Ok(vec![vec![v as f64]; count])
    }
    fn query_success(&mut self, v: VertexId, r: &Rollout) -> Result<Verdict, TeacherError> {
        let inside = |t: usize| (r.at(t)[0] - v as f64).abs() <= 0.3;
        let success = inside(r.len() - 1);
        Ok(Verdict {
            success,
            entry_step: if success {
                (0..r.len()).find(|&t| inside(t))
            } else {
                None
            },
        })
    }
}

/// Steers to the illustrated point.
#[derive(Clone, Debug)]
struct GoTo(f64);

impl Policy for GoTo {
    fn act(&self, obs: &[f64], a: &mut [f64]) {
        a[0] = ((self.0 - obs[0]) * 10.0).clamp(-1.0, 1.0);
    }
}

/// "Learns" instantly: its policy heads for the illustrations; it spends the interval's steps
/// and remembers the start state of every training episode. With `idle`, it stands still in
/// the training episodes of an interval whose index `idle` picks.
#[derive(Default)]
struct Oracle {
    target: Vec<Option<f64>>,
    starts: Vec<(EdgeId, f64)>,
    idle: Option<fn(usize) -> bool>,
}

impl EdgeLearner<Line> for Oracle {
    type Policy = GoTo;
    fn train_interval(
        &mut self,
        edge: EdgeId,
        job: &mut IntervalJob<'_, Line, GoTo>,
    ) -> Result<(), LearnError> {
        let target = job.illustrations()[0][0];
        if self.target.len() <= edge {
            self.target.resize(edge + 1, None);
        }
        self.target[edge] = Some(target);
        let policy = GoTo(target);
        let mut a = [0.0];
        let mut episode = 0;
        while let Some(obs) = job.start_episode() {
            self.starts.push((edge, obs[0]));
            let mut obs = obs.to_vec();
            let idle = self.idle.is_some_and(|f| f(episode));
            episode += 1;
            loop {
                if idle {
                    a[0] = 0.0;
                } else {
                    policy.act(&obs, &mut a);
                }
                match job.step(&a) {
                    Some((o, out)) => {
                        obs.copy_from_slice(o);
                        if out.truncated {
                            break;
                        }
                    }
                    None => return Ok(()),
                }
            }
        }
        Ok(())
    }
    fn policy(&self, edge: EdgeId) -> GoTo {
        GoTo(self.target[edge].expect("trained before asked"))
    }
}

fn task(budget: u64) -> Task {
    let src = format!(
        "name = \"line\"\n[ilg]\nsource = \"S\"\n\
         [[ilg.vertex]]\nname = \"S\"\n[[ilg.vertex]]\nname = \"A\"\n[[ilg.vertex]]\nname = \"G\"\n\
         [[ilg.edge]]\nfrom = \"S\"\nto = \"A\"\n[[ilg.edge]]\nfrom = \"A\"\nto = \"G\"\n\
         [planner]\nepisode_length = 20\ninterval_length = 100\nestimation_queries = 5\nillustration_count = 3\nbudget_steps = {budget}\n"
    );
    Task::parse(Path::new("line.toml"), &src).unwrap()
}

fn run(task: &Task, seed: u64) -> (Planner, EnvRunner<Line, Oracle, LineTeacher>) {
    let mut runner = EnvRunner::new(
        &task.ilg,
        Line { x: 0.0 },
        Oracle::default(),
        LineTeacher,
        seed,
    );
    let mut planner = Planner::new(&task.ilg, &task.planner);
    planner.run(&task.ilg, &task.planner, &mut runner).unwrap();
    (planner, runner)
}

fn entries(events: &[TeacherEvent]) -> Vec<Option<usize>> {
    events
        .iter()
        .filter_map(|e| match e {
            TeacherEvent::Query { verdict, .. } => Some(verdict.entry_step),
            _ => None,
        })
        .collect()
}

#[test]
fn intervals_train_behind_the_prefix_and_set_horizons_from_entry_steps() {
    let t = task(1_000_000);
    let (planner, runner) = run(&t, 7);
    let out = planner.outcome(&t.ilg);
    let g = t.ilg.vertex_id("G").unwrap();
    assert_eq!(
        out.stop,
        StopReason::FinalReached {
            vertex: g,
            reach: 1.0
        }
    );
    assert_eq!(planner.trace.len(), 2);

    // Interval 1 (S -> A): no prefix; horizon = latest entry step of its 5 queries + 15.
    let first = &planner.trace[0];
    assert_eq!(
        (first.steps.edge, first.steps.prefix, first.steps.estimation),
        (100, 0, 5 * 20)
    );
    let e = entries(runner.teacher.events());
    assert_eq!(e.len(), 10);
    let latest = e[..5]
        .iter()
        .map(|x| x.expect("all succeed"))
        .max()
        .unwrap();
    assert!(
        (7..=9).contains(&latest),
        "0.1 per step from about 0 to 0.7: {latest}"
    );
    assert_eq!(first.horizon, latest + 15);

    // Interval 2 (A -> G): 5 training episodes, each behind the frozen S -> A prefix.
    let h = first.horizon as u64;
    let second = &planner.trace[1];
    assert_eq!((second.steps.edge, second.steps.prefix), (100, 5 * h));
    assert_eq!(second.steps.estimation, 5 * (h + 20));
    let ag_starts: Vec<f64> = runner
        .learner
        .starts
        .iter()
        .filter(|s| s.0 == 1)
        .map(|s| s.1)
        .collect();
    assert_eq!(ag_starts.len(), 5);
    assert!(
        ag_starts.iter().all(|x| (x - 1.0).abs() <= 0.3),
        "starts in A: {ag_starts:?}"
    );
    // Entry steps of A -> G are counted from the start of its segment, not of the rollout.
    let latest2 = e[5..].iter().map(|x| x.unwrap()).max().unwrap();
    assert!(latest2 <= 10, "{latest2}");
    assert_eq!(second.horizon, latest2 + 15);

    // The final path policy: both segments with their horizons.
    let pol = runner.policies[g].as_ref().expect("G has a policy");
    assert_eq!(
        pol.segments.iter().map(|s| s.1).collect::<Vec<_>>(),
        vec![first.horizon, second.horizon]
    );

    // The teacher's counts are the human burden.
    let c = runner.teacher.counts();
    assert_eq!(
        (
            c.illustration_requests,
            c.illustrations,
            c.queries,
            c.successes
        ),
        (2, 6, 10, 10)
    );
    assert_eq!(out.steps.total(), 200 + 100 + 5 * h + 5 * (h + 20));
}

#[test]
fn the_budget_cuts_an_interval_short_and_skips_its_estimate() {
    let t = task(260);
    let (planner, runner) = run(&t, 7);
    let out = planner.outcome(&t.ilg);
    assert_eq!(out.stop, StopReason::BudgetExhausted);
    assert_eq!(planner.trace.len(), 2);
    assert_eq!(planner.trace[1].estimate, None);
    assert!(planner.trace[1].steps.edge < 100);
    assert_eq!(out.steps.total(), 260, "the budget is a hard cap");
    assert_eq!(
        runner.teacher.counts().queries,
        5,
        "no queries for the cut interval"
    );
    let a = t.ilg.vertex_id("A").unwrap();
    assert_eq!(out.final_vertex, None);
    assert_eq!(planner.state.reach[a], 1.0);
}

#[test]
fn same_seed_same_run() {
    let t = task(1_000_000);
    let (p1, r1) = run(&t, 3);
    let (p2, r2) = run(&t, 3);
    assert_eq!(p1, p2);
    assert_eq!(r1.teacher.events(), r2.teacher.events());
    assert_eq!(r1.learner.starts, r2.learner.starts);
    let (_, r3) = run(&t, 4);
    assert_ne!(
        r1.learner.starts, r3.learner.starts,
        "the seed drives the resets"
    );
}

#[test]
fn the_training_reach_counts_the_episodes_that_got_into_the_target_landmark() {
    use ilg::teacher::region::Region;
    // 100 edge steps of episodes of 30: three whole episodes and one of 10 steps (steered:
    // from about 0 it is inside A, x >= 0.7, after 7-8 steps), so 3 of 4 reach A.
    let src = "name = \"line\"\n[ilg]\nsource = \"S\"\n\
         [[ilg.vertex]]\nname = \"S\"\n[[ilg.vertex]]\nname = \"A\"\n[[ilg.vertex]]\nname = \"G\"\n\
         [[ilg.edge]]\nfrom = \"S\"\nto = \"A\"\n[[ilg.edge]]\nfrom = \"A\"\nto = \"G\"\n\
         [planner]\nepisode_length = 30\ninterval_length = 100\nestimation_queries = 5\n\
         illustration_count = 3\nbudget_steps = 1000000\n";
    let t = Task::parse(Path::new("line.toml"), src).unwrap();
    // Steers in episodes 0, 2, 3 (stands still in episode 1).
    let sometimes = || {
        EnvRunner::new(
            &t.ilg,
            Line { x: 0.0 },
            Oracle {
                idle: Some(|k| k % 3 == 1),
                ..Oracle::default()
            },
            LineTeacher,
            3,
        )
    };
    let mut runner = sometimes();
    assert_eq!(runner.last_reached(), None, "no interval yet");
    let a = Region::Box {
        low: vec![0.7],
        high: vec![1.3],
    };
    runner.landmarks = vec![None, Some(a), None];
    let mut planner = Planner::new(&t.ilg, &t.planner);
    planner.step(&t.ilg, &t.planner, &mut runner).unwrap();
    assert_eq!(runner.last_reached(), Some(0.75));
    // Without landmarks there is no figure, and the interval is otherwise the same.
    let mut bare = sometimes();
    let mut p2 = Planner::new(&t.ilg, &t.planner);
    p2.step(&t.ilg, &t.planner, &mut bare).unwrap();
    assert_eq!(bare.last_reached(), None);
    assert_eq!(p2.trace, planner.trace);
    assert_eq!(bare.teacher.events(), runner.teacher.events());
    // The next interval trains A -> G, whose landmark has no rule here: no figure.
    planner.step(&t.ilg, &t.planner, &mut runner).unwrap();
    assert_eq!(planner.trace.len(), 2);
    assert_eq!(t.ilg.edge_label(planner.trace[1].edge), "A -> G");
    assert_eq!(runner.last_reached(), None);
}
