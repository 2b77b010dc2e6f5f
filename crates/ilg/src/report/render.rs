//! `ilg render`: the maze as SVG — walls, landmarks with names, the ILG's edges, the start,
//! and optionally trajectories drawn over it. The picture a user looks at first.

use super::DrawError;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::env::gym::MazeGrid;
use crate::env::maze::{Disk, MazeMap};
use crate::run::maze_task::MazeTask;
use crate::spec::Task;
use crate::teacher::region::Region;

/// Pixels per map cell, at least.
const CELL_PX: f64 = 28.0;

/// Pixels of the picture's longer side, at least (a small maze's cells are drawn larger).
const MIN_SIDE_PX: f64 = 448.0;

/// A landmark as drawn over a maze, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A disk (the built-in mazes' landmarks).
    Disk(Disk),
    /// An axis-aligned rectangle: a box landmark's bounds on the position.
    Rect {
        /// Lower corner (x, y).
        low: [f64; 2],
        /// Upper corner (x, y).
        high: [f64; 2],
    },
}

impl Mark {
    fn center(&self) -> [f64; 2] {
        match self {
            Mark::Disk(d) => d.center,
            Mark::Rect { low, high } => [(low[0] + high[0]) / 2.0, (low[1] + high[1]) / 2.0],
        }
    }

    /// How far from the centre an edge's arrow stops.
    fn reach(&self) -> f64 {
        match self {
            Mark::Disk(d) => d.radius,
            Mark::Rect { low, high } => (high[0] - low[0]).min(high[1] - low[1]) / 2.0,
        }
    }
}

/// What [`render_svg`] draws under the trajectories: a maze and each vertex's landmark.
#[derive(Debug, Clone)]
pub struct MazePicture {
    /// The walls.
    pub map: MazeMap,
    /// The side of a cell, m.
    pub scaling: f64,
    /// Each vertex's landmark, where it has one that can be drawn.
    pub marks: Vec<Option<Mark>>,
}

impl MazePicture {
    /// A built-in maze task: its map and landmark disks.
    pub fn of_maze_task(mt: &MazeTask) -> Self {
        MazePicture {
            map: mt.env.walls().map().clone(),
            scaling: mt.env.walls().scaling(),
            marks: mt.disks.iter().map(|d| d.map(Mark::Disk)).collect(),
        }
    }

    /// A Gymnasium-Robotics maze: its grid, and each box landmark's bounds on the position
    /// (observation components `xy` and `xy + 1`, e.g. `achieved_goal`) where both are finite.
    pub fn of_gym_maze(grid: &MazeGrid, regions: &[Option<Region>], xy: usize) -> Self {
        let mark = |r: &Region| match r {
            Region::Box { low, high } if low.len() >= xy + 2 && high.len() >= xy + 2 => {
                let (l, h) = ([low[xy], low[xy + 1]], [high[xy], high[xy + 1]]);
                l.iter()
                    .chain(&h)
                    .all(|v| v.is_finite())
                    .then_some(Mark::Rect { low: l, high: h })
            }
            Region::Disk(d) => Some(Mark::Disk(*d)),
            _ => None,
        };
        MazePicture {
            map: MazeMap::from_grid(&grid.map),
            scaling: grid.scaling,
            marks: regions.iter().map(|r| r.as_ref().and_then(mark)).collect(),
        }
    }
}

/// Renders `task`'s maze `pic` with `trajectories` (each a list of (x, y) positions) to SVG
/// text.
pub fn render_svg(
    task: &Task,
    pic: &MazePicture,
    trajectories: &[Vec<[f64; 2]>],
) -> Result<String, DrawError> {
    let map = &pic.map;
    let s = pic.scaling;
    let cell = CELL_PX.max(MIN_SIDE_PX / map.cols.max(map.rows).max(1) as f64);
    let (w, h) = (map.cols as f64 * cell, map.rows as f64 * cell);
    let px = |p: [f64; 2]| -> (i32, i32) {
        (
            ((p[0] + map.cols as f64 * s / 2.0) / s * cell).round() as i32,
            ((map.rows as f64 * s / 2.0 - p[1]) / s * cell).round() as i32,
        )
    };
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (w as u32, h as u32)).into_drawing_area();
        let err = |e: DrawingAreaErrorKind<_>| DrawError {
            what: "the maze",
            reason: format!("{e:?}"),
        };
        root.fill(&WHITE).map_err(err)?;
        let wall = RGBColor(60, 60, 70);
        for i in 0..map.rows {
            for j in 0..map.cols {
                if map.is_wall(i, j) {
                    let (x0, y0) = ((j as f64 * cell) as i32, (i as f64 * cell) as i32);
                    let (x1, y1) = (
                        ((j + 1) as f64 * cell) as i32,
                        ((i + 1) as f64 * cell) as i32,
                    );
                    root.draw(&Rectangle::new([(x0, y0), (x1, y1)], wall.filled()))
                        .map_err(err)?;
                }
            }
        }
        // Trajectories under the landmarks' labels, each in its own colour.
        for (k, tr) in trajectories.iter().enumerate() {
            let colour = Palette99::pick(k).mix(0.8);
            let points: Vec<(i32, i32)> = tr.iter().map(|&p| px(p)).collect();
            root.draw(&PathElement::new(points, colour.stroke_width(2)))
                .map_err(err)?;
        }
        // ILG edges: arrows between landmark centres, offset sideways so both directions show.
        let g = &task.ilg;
        for e in &g.edges {
            let (Some(ma), Some(mb)) = (pic.marks[e.from], pic.marks[e.to]) else {
                continue;
            };
            let (a, b) = (ma.center(), mb.center());
            let (pa, pb) = (px(a), px(b));
            let (dx, dy) = ((pb.0 - pa.0) as f64, (pb.1 - pa.1) as f64);
            let len = (dx * dx + dy * dy).sqrt().max(1.0);
            let (ux, uy) = (dx / len, dy / len);
            let (ox, oy) = (-uy * 4.0, ux * 4.0);
            let (trim_a, trim_b) = (ma.reach() / s * cell, mb.reach() / s * cell);
            let p0 = (
                (pa.0 as f64 + ux * trim_a + ox) as i32,
                (pa.1 as f64 + uy * trim_a + oy) as i32,
            );
            let p1 = (
                (pb.0 as f64 - ux * trim_b + ox) as i32,
                (pb.1 as f64 - uy * trim_b + oy) as i32,
            );
            let arrow = RGBColor(200, 60, 30);
            root.draw(&PathElement::new(vec![p0, p1], arrow.stroke_width(2)))
                .map_err(err)?;
            let head = |sx: f64| {
                (
                    (p1.0 as f64 - ux * 9.0 + sx * uy * 5.0) as i32,
                    (p1.1 as f64 - uy * 9.0 - sx * ux * 5.0) as i32,
                )
            };
            root.draw(&Polygon::new(
                vec![p1, head(1.0), head(-1.0)],
                arrow.filled(),
            ))
            .map_err(err)?;
        }
        // Landmarks with their names; the source's in green, finals' in gold.
        for (v, m) in pic.marks.iter().enumerate() {
            let Some(m) = m else { continue };
            let fill = if v == g.source {
                RGBColor(60, 170, 80)
            } else if g.is_final(v) {
                RGBColor(230, 170, 20)
            } else {
                RGBColor(70, 120, 220)
            };
            let c = px(m.center());
            match m {
                Mark::Disk(d) => {
                    let r = (d.radius / s * cell).round() as i32;
                    root.draw(&Circle::new(c, r, fill.mix(0.35).filled()))
                        .map_err(err)?;
                    root.draw(&Circle::new(c, r, fill.stroke_width(2)))
                        .map_err(err)?;
                }
                Mark::Rect { low, high } => {
                    // Screen y grows downwards: the upper corner's y is the top.
                    let corners = [px([low[0], high[1]]), px([high[0], low[1]])];
                    root.draw(&Rectangle::new(corners, fill.mix(0.35).filled()))
                        .map_err(err)?;
                    root.draw(&Rectangle::new(corners, fill.stroke_width(2)))
                        .map_err(err)?;
                }
            }
            let style = ("sans-serif", 16)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Center));
            root.draw(&Text::new(g.name(v).to_string(), c, style))
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(out)
}
