//! RCE end to end (the paper's "RCE 100 / 1000 examples" baseline): the same RCE learner on
//! the whole task, from the source straight to the final landmark, with that many examples of
//! the final landmark and an episode as long as the whole route (route edges ×
//! `episode_length`).
//!
//! It is run as ILG-Learn on the one-edge ILG source → final, which the task file of the
//! baseline spells out ([`end_to_end_task`]): the learner, the run directory, checkpoints,
//! resume, evaluation and plots are those of `ilg train`. Two variants:
//! - [`RceVariant::Plain`], the paper's baseline: `estimation = "none"`, so no teacher is
//!   asked anything, there is no early stop, the whole budget is spent and the final policy is
//!   evaluated;
//! - [`RceVariant::Estimated`]: the planner estimates the edge with its success queries after
//!   every interval, keeps the best-estimated snapshot and stops once the estimate passes the
//!   success threshold (estimation rollouts count as env steps, as ILG-Learn's do).
//!
//! Both are evaluated over the original task's evaluation horizon (written into the derived
//! task as `eval_horizon`), the protocol of every method (`docs/baselines.md`).

use super::BaselineError;
use crate::run::end_to_end_name;
use crate::spec::Task;

/// `ilg baseline rce --profile quick`: 64 hidden units, as `ilg train`'s quick profile; the
/// intervals stay the task file's (the paper's 100k): the plain baseline evaluates after each,
/// and an estimate of the estimated variant costs `estimation_queries` whole-route episodes
/// (30 × 800 steps on DiagonalMaze3x3).
pub const RCE_QUICK_PROFILE: &[&str] = &["learner.hidden=64"];

/// [`RCE_QUICK_PROFILE`] as overrides, for any task (RCE's intervals are not shortened, so
/// nothing the planner counts in intervals changes).
pub fn rce_quick_profile(_: &crate::planner::PlannerConfig) -> Vec<String> {
    RCE_QUICK_PROFILE.iter().map(|s| s.to_string()).collect()
}

/// Which RCE end to end to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RceVariant {
    /// The paper's baseline: no teacher queries, the whole budget, the final policy.
    Plain,
    /// Estimated after every interval with success queries, early stop, best estimate kept.
    Estimated,
}

/// The task file of RCE end to end on `task` (whose file text is `text`): the same env,
/// planner and learner sections, an ILG of the source and the final landmark of the task's
/// shortest source→final route joined by one edge, `illustration_count = examples`,
/// `episode_length` = route edges × the task's episode_length, `eval_horizon` = the task's
/// evaluation horizon, and for [`RceVariant::Plain`] `estimation = "none"`.
pub fn end_to_end_task(
    task: &Task,
    text: &str,
    examples: usize,
    variant: RceVariant,
) -> Result<String, BaselineError> {
    let err = |m: String| BaselineError::EndToEnd(m);
    if examples == 0 {
        return Err(err("it needs at least 1 example".into()));
    }
    let route = task
        .ilg
        .shortest_path_to_final()
        .ok_or_else(|| err("no final is reachable from the source".into()))?;
    let (s, g) = (
        route[0],
        *route.last().expect("invariant: a route has a vertex"),
    );
    let mut doc: toml::Table = toml::from_str(text).map_err(|e| err(e.to_string()))?;
    let vertex = |v: usize| -> Result<toml::Value, BaselineError> {
        let name = task.ilg.name(v);
        let mut x = doc
            .get("ilg")
            .and_then(|i| i.get("vertex"))
            .and_then(|vs| vs.as_array())
            .and_then(|vs| {
                vs.iter()
                    .find(|x| x.get("name").and_then(|n| n.as_str()) == Some(name))
            })
            .cloned()
            .ok_or_else(|| err(format!("vertex \"{name}\" is not in the task file's [ilg]")))?;
        // An illustrations file as the task resolved it (relative to its own file), since the
        // derived task lives elsewhere.
        if let (Some(f), Some(t)) = (&task.ilg.vertices[v].illustrations, x.as_table_mut()) {
            let key = if task.ilg.vertices[v].illustrations_are_states {
                "illustration_states"
            } else {
                "illustrations"
            };
            let abs = std::path::absolute(f).unwrap_or_else(|_| f.clone());
            t.insert(key.into(), abs.to_string_lossy().into_owned().into());
        }
        Ok(x)
    };
    let (sv, gv) = (vertex(s)?, vertex(g)?);
    let (sn, gn) = (task.ilg.name(s).to_string(), task.ilg.name(g).to_string());
    let mut ilg = toml::Table::new();
    ilg.insert("source".into(), sn.clone().into());
    ilg.insert("finals".into(), vec![toml::Value::from(gn.clone())].into());
    ilg.insert("vertex".into(), vec![sv, gv].into());
    let mut edge = toml::Table::new();
    edge.insert("from".into(), sn.into());
    edge.insert("to".into(), gn.into());
    ilg.insert("edge".into(), vec![toml::Value::from(edge)].into());
    doc.insert("ilg".into(), ilg.into());
    let edges = route.len() - 1;
    let planner = doc
        .entry("planner")
        .or_insert_with(|| toml::Table::new().into())
        .as_table_mut()
        .ok_or_else(|| err("[planner] is not a table".into()))?;
    planner.insert("illustration_count".into(), (examples as i64).into());
    planner.insert(
        "episode_length".into(),
        ((edges * task.planner.episode_length) as i64).into(),
    );
    planner.insert(
        "eval_horizon".into(),
        (task.planner.eval_horizon_for(edges) as i64).into(),
    );
    match variant {
        RceVariant::Plain => drop(planner.insert("estimation".into(), "none".into())),
        RceVariant::Estimated if !task.planner.estimation.asks() => {
            drop(planner.insert("estimation".into(), "fixed".into()));
        }
        RceVariant::Estimated => {}
    }
    doc.insert("name".into(), end_to_end_name(&task.name, examples).into());
    doc.insert(
        "description".into(),
        format!(
            "RCE end to end on {}{}: one edge {} -> {} with {examples} examples, episodes of {} \
             route edges",
            task.name,
            match variant {
                RceVariant::Plain => "",
                RceVariant::Estimated => " (estimated with success queries)",
            },
            task.ilg.name(s),
            task.ilg.name(g),
            edges
        )
        .into(),
    );
    Ok(format!(
        "# Generated by `ilg baseline rce` from the task file of {}.\n{}",
        task.name,
        toml::to_string(&doc).map_err(|e| err(e.to_string()))?
    ))
}
