//! Pictures of runs: learning curves (whole-task success against env steps; seeds of one
//! configuration as a mean line with a min–max band, several configurations in one figure),
//! and the ILG with what the planner learned on each edge (the paper's Figure 4).

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::VecDeque;
use std::path::Path;

use super::DrawError;
use crate::graph::Ilg;
use crate::planner::{Planner, path_vertices};

pub use crate::run::CurvePoint;
use crate::run::{LabelledCurve, Run, RunError, RunKind};

/// One configuration's runs (one per seed): (label, points of each run).
#[derive(Debug, Clone)]
pub struct CurveGroup {
    /// Legend label.
    pub label: String,
    /// Each seed's curve, in order of env steps (an offline run's: its one final point).
    pub runs: Vec<Vec<CurvePoint>>,
    /// Runs trained offline on demonstrations (BC, Diffusion Policy): drawn as a dashed level
    /// line at the mean final success across the figure, with the seeds' min–max as a band.
    pub offline: bool,
    /// Per run: not finished, so it ends at its last point (a finished run that stopped early
    /// is extended flat, the paper's convention). Missing entries count as finished.
    pub unfinished: Vec<bool>,
    /// Per run: its seed. Missing entries count as distinct seeds.
    pub seeds: Vec<u64>,
}

impl CurveGroup {
    /// How the legend counts the group's runs: "3 seeds", or "2 runs of 1 seed" when runs share
    /// a seed (a fork and its original, say), so that a band is not read as a spread of seeds.
    fn count(&self) -> String {
        let n = self.runs.len();
        let mut distinct = self.seeds.clone();
        distinct.sort_unstable();
        distinct.dedup();
        let seeds = distinct.len() + n.saturating_sub(self.seeds.len());
        let plural = |k: usize| if k == 1 { "" } else { "s" };
        if seeds >= n {
            format!("{n} seed{}", plural(n))
        } else {
            format!("{n} runs of {seeds} seed{}", plural(seeds))
        }
    }
}

/// What the curves' y axis shows.
#[derive(Debug, Clone, PartialEq)]
pub struct YAxis {
    /// The axis label.
    pub desc: String,
    /// The axis range.
    pub range: (f64, f64),
    /// The value of a run before its first point (whole-task success: 0, nothing learned
    /// yet); `None`: unknown, so nothing is drawn there.
    pub before_first: Option<f64>,
    /// The legend in the upper left corner rather than the lower right (where curves that
    /// start at 0 and rise leave room).
    pub legend_upper_left: bool,
}

impl YAxis {
    /// Whole-task success, 0 to 1 (`ilg plot`'s default).
    pub fn success() -> Self {
        YAxis {
            desc: "whole-task success".into(),
            range: (0.0, 1.02),
            before_first: Some(0.0),
            legend_upper_left: false,
        }
    }

    /// A metrics.csv column: its name, a range from 0 to 1 widened to hold every value, the
    /// legend in the upper left.
    pub fn column(name: &str, groups: &[CurveGroup]) -> Self {
        let values = groups
            .iter()
            .flat_map(|g| g.runs.iter().flatten().map(|p| p.1));
        let (lo, hi) = values.fold((0.0f64, 1.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let pad = 0.02 * (hi - lo);
        YAxis {
            desc: name.into(),
            range: (if lo < 0.0 { lo - pad } else { 0.0 }, hi + pad),
            before_first: None,
            legend_upper_left: true,
        }
    }
}

/// The value of a run's curve at env step x: the last point at or before x, `before_first`
/// before the first; after the run's last point, flat for a finished run and unknown (None)
/// for an unfinished one.
fn at(rows: &[CurvePoint], x: f64, unfinished: bool, before_first: Option<f64>) -> Option<f64> {
    if unfinished && rows.last().is_none_or(|r| x > r.0 as f64) {
        return None;
    }
    match rows.iter().take_while(|r| r.0 as f64 <= x).last() {
        Some(r) => Some(r.1),
        None => before_first,
    }
}

/// The legend's labels: with two groups or more, the `key=value` settings every group's label
/// has are left out of each (and returned, in the first label's order, for one line under the
/// plot), so that a legend of runs with long shared overrides names what differs.
fn legend_labels(groups: &[CurveGroup]) -> (Vec<String>, Vec<String>) {
    let tokens: Vec<Vec<&str>> = groups
        .iter()
        .map(|g| g.label.split(' ').collect())
        .collect();
    let common: Vec<String> = match tokens.split_first() {
        Some((first, rest)) if !rest.is_empty() => first
            .iter()
            .filter(|t| t.contains('=') && rest.iter().all(|r| r.contains(t)))
            .map(|t| t.to_string())
            .collect(),
        _ => Vec::new(),
    };
    let shown: Vec<String> = tokens
        .iter()
        .map(|ts| {
            ts.iter()
                .filter(|t| !common.iter().any(|c| c == *t))
                .copied()
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect();
    // Labels that were only shared settings stay whole.
    if shown.iter().any(|l| l.trim().is_empty()) {
        return (groups.iter().map(|g| g.label.clone()).collect(), Vec::new());
    }
    (shown, common)
}

/// Whole-task success curves as SVG text ([`curves_svg_on`] with [`YAxis::success`]).
pub fn curves_svg(groups: &[CurveGroup], title: &str) -> Result<String, DrawError> {
    curves_svg_on(groups, title, &YAxis::success())
}

/// Learning curves as SVG text on the y axis `y`. Offline groups (BC, Diffusion Policy) are
/// level lines over the env-step range of the others, so at least one group must learn from
/// env steps.
pub fn curves_svg_on(groups: &[CurveGroup], title: &str, y: &YAxis) -> Result<String, DrawError> {
    if !groups.is_empty() && groups.iter().all(|g| g.offline) {
        return Err(DrawError {
            what: "the curves",
            reason:
                "every run given was trained offline on demonstrations (BC, Diffusion Policy): \
                     they have a final success, not a curve over env steps; plot them beside \
                     a run that learns from env steps (ILG-Learn, RCE, HRM), or see `ilg table`"
                    .into(),
        });
    }
    let x_max = groups
        .iter()
        .filter(|g| !g.offline)
        .flat_map(|g| g.runs.iter().flat_map(|r| r.last()))
        .map(|r| r.0 as f64)
        .fold(1.0, f64::max);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (800, 500)).into_drawing_area();
        let err = |e: DrawingAreaErrorKind<_>| DrawError {
            what: "the curves",
            reason: format!("{e:?}"),
        };
        root.fill(&WHITE).map_err(err)?;
        // A long title (many tasks) in a smaller font, so that it fits the width.
        let title_size = (22.0f64)
            .min(1300.0 / title.chars().count().max(1) as f64)
            .max(8.0);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", title_size))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..x_max, y.range.0..y.range.1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("environment steps (edge + prefix + estimation)")
            .y_desc(&y.desc)
            // One decimal, and no "-0.0" at zero.
            .y_label_formatter(&|v| format!("{:.1}", if v.abs() < 1e-9 { 0.0 } else { *v }))
            .x_label_formatter(&|x| {
                if x_max >= 2e6 {
                    format!("{:.1}M", x / 1e6)
                } else {
                    format!("{:.0}k", x / 1e3)
                }
            })
            .draw()
            .map_err(err)?;
        let grid: Vec<f64> = (0..=200).map(|i| x_max * i as f64 / 200.0).collect();
        let (shown, common) = legend_labels(groups);
        if !common.is_empty() {
            let mut line = format!("every curve: {}", common.join(" "));
            if line.chars().count() > 170 {
                line = line.chars().take(169).collect::<String>() + "…";
            }
            root.draw(&Text::new(line, (15, 488), ("sans-serif", 9)))
                .map_err(err)?;
        }
        for (k, g) in groups.iter().enumerate() {
            let colour = Palette99::pick(k);
            if g.offline {
                draw_level(&mut chart, g, colour, x_max).map_err(err)?;
                continue;
            }
            // Where no run of the group is known any more (all unfinished and past their last
            // points), the line ends; an unfinished run's last point is on the line's grid.
            let mut xs = grid.clone();
            xs.extend(
                g.runs
                    .iter()
                    .zip(&g.unfinished)
                    .filter(|(_, u)| **u)
                    .filter_map(|(r, _)| r.last().map(|p| p.0 as f64)),
            );
            xs.sort_by(f64::total_cmp);
            xs.dedup();
            let stats: Vec<(f64, f64, f64, f64)> = xs
                .iter()
                .filter_map(|&x| {
                    let v: Vec<f64> = g
                        .runs
                        .iter()
                        .enumerate()
                        .filter_map(|(i, r)| {
                            at(r, x, g.unfinished.get(i) == Some(&true), y.before_first)
                        })
                        .collect();
                    if v.is_empty() {
                        return None;
                    }
                    let mean = v.iter().sum::<f64>() / v.len() as f64;
                    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    Some((x, mean, lo, hi))
                })
                .collect();
            if g.runs.len() > 1 {
                let mut band: Vec<(f64, f64)> = stats.iter().map(|s| (s.0, s.3)).collect();
                band.extend(stats.iter().rev().map(|s| (s.0, s.2)));
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        band,
                        colour.mix(0.2).filled(),
                    )))
                    .map_err(err)?;
            }
            let running = g.unfinished.iter().filter(|&&u| u).count();
            let label = format!(
                "{} ({}{}{})",
                shown[k],
                g.count(),
                if g.runs.len() > 1 {
                    ", mean and min–max"
                } else {
                    ""
                },
                if running > 0 {
                    format!(", {running} unfinished")
                } else {
                    String::new()
                }
            );
            chart
                .draw_series(LineSeries::new(
                    stats.iter().map(|s| (s.0, s.1)),
                    colour.stroke_width(2),
                ))
                .map_err(err)?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        // Long labels (settings of several runs) in a smaller font, so that the legend box
        // fits the plot's width (~0.5 font sizes per character as drawn; the suffix ~45 characters).
        let longest = shown
            .iter()
            .map(|l| l.chars().count() + 45)
            .max()
            .unwrap_or(1);
        let legend_size = (12.0f64).min(680.0 / (0.5 * longest as f64)).max(7.0);
        chart
            .configure_series_labels()
            .legend_area_size(32)
            .label_font(("sans-serif", legend_size))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(if y.legend_upper_left {
                SeriesLabelPosition::UpperLeft
            } else {
                SeriesLabelPosition::LowerRight
            })
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(out)
}

/// An offline group: its seeds' final successes as a dashed level line at their mean over
/// [0, x_max], with a band from their min to their max when there are several.
fn draw_level<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    g: &CurveGroup,
    colour: PaletteColor<Palette99>,
    x_max: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let colour = {
        let c = colour.to_rgba();
        RGBColor(c.0, c.1, c.2)
    };
    let finals: Vec<f64> = g
        .runs
        .iter()
        .filter_map(|r| r.last())
        .map(|p| p.1)
        .collect();
    let n = finals.len();
    let mean = finals.iter().sum::<f64>() / n.max(1) as f64;
    let lo = finals.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if n > 1 {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(0.0, lo), (x_max, hi)],
            colour.mix(0.15).filled(),
        )))?;
    }
    let label = format!(
        "{} (offline: final success, {}{})",
        g.label,
        g.count(),
        if n > 1 { ", mean and min–max" } else { "" }
    );
    // Dashes of 1/80 of the width, drawn as separate segments.
    let dash = x_max / 80.0;
    let segments = (0..40).map(move |i| {
        let x0 = 2.0 * i as f64 * dash;
        PathElement::new(vec![(x0, mean), (x0 + dash, mean)], colour.stroke_width(2))
    });
    chart
        .draw_series(segments)?
        .label(label)
        .legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (8, 0)], colour.stroke_width(2))
                + PathElement::new(vec![(12, 0), (20, 0)], colour.stroke_width(2))
        });
    Ok(())
}

/// The ILG after a run: vertices with their reach (explored ones filled), every edge with its
/// intervals and best estimate (learned solid, abandoned dashed grey, untried light), the
/// chosen path in green.
pub fn graph_svg(g: &Ilg, planner: &Planner, title: &str) -> Result<String, DrawError> {
    // Layered layout: depth = BFS distance from the source; unreachable vertices last.
    let mut depth = vec![usize::MAX; g.len()];
    depth[g.source] = 0;
    let mut q = VecDeque::from([g.source]);
    while let Some(u) = q.pop_front() {
        for e in g.out_edges(u) {
            let v = g.edges[e].to;
            if depth[v] == usize::MAX {
                depth[v] = depth[u] + 1;
                q.push_back(v);
            }
        }
    }
    let max_d = depth
        .iter()
        .filter(|&&d| d != usize::MAX)
        .max()
        .copied()
        .unwrap_or(0)
        + 1;
    for d in depth.iter_mut() {
        if *d == usize::MAX {
            *d = max_d;
        }
    }
    let layers = depth.iter().max().copied().unwrap_or(0) + 1;
    let mut slot = vec![0usize; g.len()];
    let mut count = vec![0usize; layers];
    for v in 0..g.len() {
        slot[v] = count[depth[v]];
        count[depth[v]] += 1;
    }
    let tallest = count.iter().max().copied().unwrap_or(1);
    let (w, h) = (220 * layers as u32 + 80, 110 * tallest as u32 + 120);
    let pos = |v: usize| -> (i32, i32) {
        let n = count[depth[v]] as f64;
        let y = 80.0 + (slot[v] as f64 + 0.5) * (h as f64 - 100.0) / n;
        (70 + 220 * depth[v] as i32, y as i32)
    };
    let s = &planner.state;
    let chosen: Vec<usize> = s
        .best_final(g)
        .and_then(|f| s.path[f].clone())
        .unwrap_or_default();
    let on_path = |v: usize| {
        s.best_final(g).is_some_and(|f| {
            s.path[f]
                .as_ref()
                .is_some_and(|p| path_vertices(g, p).contains(&v))
        })
    };
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (w, h)).into_drawing_area();
        let err = |e: DrawingAreaErrorKind<_>| DrawError {
            what: "the graph",
            reason: format!("{e:?}"),
        };
        root.fill(&WHITE).map_err(err)?;
        let centred = |size| {
            ("sans-serif", size)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Center))
        };
        root.draw(&Text::new(
            title.to_string(),
            (w as i32 / 2, 22),
            centred(18),
        ))
        .map_err(err)?;
        for (e, edge) in g.edges.iter().enumerate() {
            let (a, b) = (pos(edge.from), pos(edge.to));
            let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
            let len = (dx * dx + dy * dy).sqrt().max(1.0);
            let (ux, uy) = (dx / len, dy / len);
            let (ox, oy) = (-uy * 6.0, ux * 6.0);
            let p0 = (
                (a.0 as f64 + ux * 28.0 + ox) as i32,
                (a.1 as f64 + uy * 28.0 + oy) as i32,
            );
            let p1 = (
                (b.0 as f64 - ux * 28.0 + ox) as i32,
                (b.1 as f64 - uy * 28.0 + oy) as i32,
            );
            let colour = if chosen.contains(&e) {
                RGBColor(20, 150, 60)
            } else if s.learned[e] {
                RGBColor(40, 40, 40)
            } else if s.abandoned[e] {
                RGBColor(170, 170, 170)
            } else if s.intervals[e] > 0 {
                RGBColor(60, 100, 200)
            } else {
                RGBColor(215, 215, 215)
            };
            let width = if chosen.contains(&e) { 4 } else { 2 };
            if s.abandoned[e] {
                // Dashed: short segments.
                let n = (len / 10.0) as usize;
                for k in (0..n).step_by(2) {
                    let t0 = k as f64 / n as f64;
                    let t1 = ((k + 1) as f64 / n as f64).min(1.0);
                    let lerp = |t: f64| {
                        (
                            (p0.0 as f64 + (p1.0 - p0.0) as f64 * t) as i32,
                            (p0.1 as f64 + (p1.1 - p0.1) as f64 * t) as i32,
                        )
                    };
                    root.draw(&PathElement::new(
                        vec![lerp(t0), lerp(t1)],
                        colour.stroke_width(width),
                    ))
                    .map_err(err)?;
                }
            } else {
                root.draw(&PathElement::new(vec![p0, p1], colour.stroke_width(width)))
                    .map_err(err)?;
            }
            let head = |sx: f64| {
                (
                    (p1.0 as f64 - ux * 12.0 + sx * uy * 6.0) as i32,
                    (p1.1 as f64 - uy * 12.0 - sx * ux * 6.0) as i32,
                )
            };
            root.draw(&Polygon::new(
                vec![p1, head(1.0), head(-1.0)],
                colour.filled(),
            ))
            .map_err(err)?;
            if s.intervals[e] > 0 {
                let mid = (
                    (p0.0 + p1.0) / 2 + (ox * 2.0) as i32,
                    (p0.1 + p1.1) / 2 + (oy * 2.0) as i32 - 16,
                );
                let label = format!("{}× best {:.2}", s.intervals[e], s.best_p[e]);
                root.draw(&Text::new(label, mid, centred(13)))
                    .map_err(err)?;
            }
        }
        for v in 0..g.len() {
            let c = pos(v);
            let fill = if on_path(v) {
                RGBColor(150, 220, 160)
            } else if s.explored[v] {
                RGBColor(190, 205, 240)
            } else {
                RGBColor(245, 245, 245)
            };
            root.draw(&Circle::new(c, 26, fill.filled())).map_err(err)?;
            let ring = if g.is_final(v) {
                RGBColor(200, 140, 0)
            } else {
                RGBColor(60, 60, 60)
            };
            root.draw(&Circle::new(c, 26, ring.stroke_width(2)))
                .map_err(err)?;
            root.draw(&Text::new(
                g.name(v).to_string(),
                (c.0, c.1 - 6),
                centred(14),
            ))
            .map_err(err)?;
            root.draw(&Text::new(
                format!("{:.2}", s.reach[v]),
                (c.0, c.1 + 10),
                centred(12),
            ))
            .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(out)
}

/// The learning curve of the run in `dir`, whatever made it (ILG-Learn, RCE end to end, HRM);
/// for a finished BC or Diffusion Policy run, its final success as an offline curve.
pub fn run_curve(dir: &Path) -> Result<LabelledCurve, RunError> {
    let mut online = match RunKind::read(dir)?.0 {
        RunKind::Hrm => crate::baseline::hrm_curve(dir)?,
        RunKind::Ilg => Run::peek(dir)?.curve(),
        RunKind::Bc | RunKind::Diffusion => {
            let s = crate::report::table::summarise(dir)?;
            let Some((success, _)) = s.success else {
                return Err(RunError::Dir(format!(
                    "{} is an unfinished {} run: it has no final success to draw yet (it \
                     trains offline, so there is no curve over env steps before it ends)",
                    dir.display(),
                    s.method
                )));
            };
            let label = format!("{} {} {}", s.task, s.method, s.config)
                .trim_end()
                .to_string();
            return Ok(LabelledCurve {
                task: s.task,
                label,
                curve: vec![(0, success)],
                offline: true,
                unfinished: false,
                seed: s.seed,
            });
        }
    };
    online.unfinished = !dir.join("result.json").exists();
    Ok(online)
}

/// The curve of one metrics.csv column of the run in `dir` (an ILG-Learn, RCE or HRM run:
/// one that learns from env steps) against env steps, labelled as [`run_curve`] labels it;
/// rows where the column is empty are left out.
pub fn run_metric_curve(dir: &Path, column: &str) -> Result<LabelledCurve, RunError> {
    let mut c = run_curve(dir)?;
    let path = dir.join("metrics.csv");
    if c.offline {
        return Err(RunError::Dir(format!(
            "{} trains offline on demonstrations: it has no {column} over env steps (leave it \
             out, or plot whole-task success without --metric)",
            dir.display()
        )));
    }
    let bad = |e: String| RunError::Dir(format!("{}: {e}", path.display()));
    c.curve.clear();
    if !path.exists() {
        return Ok(c);
    }
    let mut rd = csv::Reader::from_path(&path).map_err(|e| bad(e.to_string()))?;
    let head = rd.headers().map_err(|e| bad(e.to_string()))?.clone();
    let find = |name: &str| head.iter().position(|h| h == name);
    let steps = find("env_steps").ok_or_else(|| bad("no env_steps column".into()))?;
    let Some(col) = find(column) else {
        let names: Vec<&str> = head.iter().filter(|h| *h != "env_steps").collect();
        return Err(bad(format!(
            "no column {column:?}; its columns: {}",
            names.join(", ")
        )));
    };
    for (i, row) in rd.records().enumerate() {
        let row = row.map_err(|e| bad(e.to_string()))?;
        let cell = |k: usize| row.get(k).unwrap_or("").trim();
        let x: u64 = cell(steps)
            .parse()
            .map_err(|_| bad(format!("row {}: env_steps {:?}", i + 2, cell(steps))))?;
        if let Ok(v) = cell(col).parse::<f64>()
            && v.is_finite()
        {
            c.curve.push((x, v));
        }
    }
    Ok(c)
}

/// Curves of one label (task and settings) in one group, in the order first seen; and the
/// tasks, in the same order.
pub fn group_curves(curves: Vec<LabelledCurve>) -> (Vec<CurveGroup>, Vec<String>) {
    let mut groups: Vec<CurveGroup> = Vec::new();
    let mut tasks = Vec::new();
    for c in curves {
        if !tasks.contains(&c.task) {
            tasks.push(c.task);
        }
        match groups.iter_mut().find(|g| g.label == c.label) {
            Some(g) => {
                g.runs.push(c.curve);
                g.unfinished.push(c.unfinished);
                g.seeds.push(c.seed);
            }
            None => groups.push(CurveGroup {
                label: c.label,
                runs: vec![c.curve],
                offline: c.offline,
                unfinished: vec![c.unfinished],
                seeds: vec![c.seed],
            }),
        }
    }
    (groups, tasks)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn group(label: &str, runs: Vec<Vec<CurvePoint>>, offline: bool) -> CurveGroup {
        CurveGroup {
            label: label.into(),
            runs,
            offline,
            unfinished: Vec::new(),
            seeds: Vec::new(),
        }
    }

    /// A finished run that stopped early is flat after its end; an unfinished one ends at its
    /// last point, and a group's line goes on only as far as some run of it is known.
    #[test]
    fn unfinished_runs_end_at_their_last_point() {
        let r = [(100_000, 0.5), (200_000, 1.0)];
        let zero = Some(0.0);
        assert_eq!(at(&r, 50_000.0, true, zero), Some(0.0));
        assert_eq!(at(&r, 150_000.0, true, zero), Some(0.5));
        assert_eq!(at(&r, 200_000.0, true, zero), Some(1.0));
        assert_eq!(at(&r, 250_000.0, true, zero), None);
        assert_eq!(at(&r, 3e6, false, zero), Some(1.0));
        // Not evaluated yet: nothing known anywhere.
        assert_eq!(at(&[], 0.0, true, zero), None);
        assert_eq!(at(&[], 5.0, false, zero), Some(0.0));
        // Another column (`--metric`) is unknown before its first point, not 0.
        assert_eq!(at(&r, 50_000.0, false, None), None);
        assert_eq!(at(&r, 150_000.0, false, None), Some(0.5));
        let mut g = group("RCE", vec![r.to_vec()], false);
        g.unfinished = vec![true];
        let done = group("HRM", vec![vec![(3_000_000, 0.0)]], false);
        let svg = curves_svg(&[g, done], "t").unwrap();
        assert!(svg.contains("RCE (1 seed, 1 unfinished)"), "{svg}");
        assert!(svg.contains("HRM (1 seed)"), "{svg}");
        // The unfinished line has the grid points up to 200k of the 3M axis (201 points over
        // it: 0, 15k, ..., 195k) and its own last point, the finished one all 201.
        let counts: Vec<usize> = svg
            .split("<polyline")
            .skip(1)
            .map(|p| {
                let pts = p
                    .split("points=\"")
                    .nth(1)
                    .unwrap()
                    .split('"')
                    .next()
                    .unwrap();
                pts.split_whitespace().count()
            })
            .collect();
        assert!(counts.contains(&15) && counts.contains(&201), "{counts:?}");
    }

    /// Settings every curve shares go under the plot once; the legend names what differs.
    #[test]
    fn shared_settings_leave_the_legend_for_one_line_under_the_plot() {
        let a = group(
            "StackAB hidden=64 ill=10 limit=500 (resume)",
            vec![vec![(10, 0.1)]],
            false,
        );
        let b = group(
            "StackAB hidden=64 ill=50 limit=500",
            vec![vec![(10, 0.2)]],
            false,
        );
        let (shown, common) = legend_labels(&[a.clone(), b.clone()]);
        assert_eq!(common, ["hidden=64", "limit=500"]);
        assert_eq!(shown, ["StackAB ill=10 (resume)", "StackAB ill=50"]);
        let svg = curves_svg(&[a.clone(), b], "t").unwrap();
        assert!(svg.contains("every curve: hidden=64 limit=500"), "{svg}");
        assert!(svg.contains("StackAB ill=10 (resume) (1 seed)"), "{svg}");
        // One group: its label as it is, no line under the plot.
        let (shown, common) = legend_labels(std::slice::from_ref(&a));
        assert!(common.is_empty());
        assert_eq!(shown, std::slice::from_ref(&a.label));
        assert!(!curves_svg(&[a], "t").unwrap().contains("every curve"));
        // Labels that are nothing but shared settings are kept whole.
        let (c, d) = (group("x=1", vec![], false), group("x=1 y=2", vec![], false));
        let (shown, common) = legend_labels(&[c, d]);
        assert!(common.is_empty());
        assert_eq!(shown, ["x=1", "x=1 y=2"]);
    }

    /// Offline runs are level lines over the env-step range of the others (their one point at
    /// step 0 does not set the axis), named as offline in the legend; alone they are refused.
    #[test]
    fn offline_runs_are_level_lines_beside_curves() {
        let online = group("ILG", vec![vec![(100_000, 0.2), (3_000_000, 0.9)]], false);
        let bc = group("BC", vec![vec![(0, 0.5)], vec![(0, 0.7)]], true);
        let svg = curves_svg(&[online, bc], "t").unwrap();
        assert!(
            svg.contains("BC (offline: final success, 2 seeds, mean and min–max)"),
            "{svg}"
        );
        assert!(svg.contains("ILG (1 seed)"), "{svg}");
        // The x axis runs to the online run's 3M steps.
        assert!(svg.contains(">\n3.0M\n</text>"), "{svg}");
        // Dashes: 40 two-point segments of the offline line beside the one curve.
        let lines = svg.matches("<polyline").count();
        assert!(lines >= 41, "{lines} polylines");
        let only = group("BC", vec![vec![(0, 0.5)]], true);
        let e = curves_svg(&[only], "t").unwrap_err();
        assert!(e.reason.contains("trained offline"), "{}", e.reason);
    }

    /// Runs that share a seed (a fork and its original) are counted as runs, not as seeds.
    #[test]
    fn runs_of_one_seed_are_not_counted_as_seeds() {
        let mut g = group("StackAB", vec![vec![(10, 0.1)], vec![(20, 0.3)]], false);
        g.seeds = vec![0, 0];
        assert_eq!(g.count(), "2 runs of 1 seed");
        let svg = curves_svg(std::slice::from_ref(&g), "t").unwrap();
        assert!(
            svg.contains("StackAB (2 runs of 1 seed, mean and min–max)"),
            "{svg}"
        );
        g.seeds = vec![0, 1];
        assert_eq!(g.count(), "2 seeds");
        g.runs.push(vec![(30, 0.5)]);
        g.seeds.push(1);
        assert_eq!(g.count(), "3 runs of 2 seeds");
        // Seeds not given count as distinct.
        g.seeds.clear();
        assert_eq!(g.count(), "3 seeds");
        // Curves grouped from runs carry their seeds.
        let curve = |seed| LabelledCurve {
            task: "T".into(),
            label: "T x".into(),
            curve: vec![(1, 0.0)],
            offline: false,
            unfinished: false,
            seed,
        };
        let (groups, _) = group_curves(vec![curve(3), curve(3), curve(4)]);
        assert_eq!(groups[0].count(), "3 runs of 2 seeds");
    }
}
