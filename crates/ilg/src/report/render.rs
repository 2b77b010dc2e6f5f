//! `ilg render`: the maze as SVG — walls, landmark disks with names, the ILG's edges, the
//! start, and optionally trajectories drawn over it. The picture a user looks at first.

use super::DrawError;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::env::maze::Disk;
use crate::run::maze_task::MazeTask;
use crate::spec::Task;

/// Pixels per map cell.
const CELL_PX: f64 = 28.0;

/// Renders `task`'s maze with `trajectories` (each a list of (x, y) positions) to SVG text.
pub fn render_svg(
    task: &Task,
    mt: &MazeTask,
    trajectories: &[Vec<[f64; 2]>],
) -> Result<String, DrawError> {
    let map = mt.env.walls().map();
    let s = mt.env.walls().scaling();
    let (w, h) = (map.cols as f64 * CELL_PX, map.rows as f64 * CELL_PX);
    let px = |p: [f64; 2]| -> (i32, i32) {
        (
            ((p[0] + map.cols as f64 * s / 2.0) / s * CELL_PX).round() as i32,
            ((map.rows as f64 * s / 2.0 - p[1]) / s * CELL_PX).round() as i32,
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
                    let (x0, y0) = ((j as f64 * CELL_PX) as i32, (i as f64 * CELL_PX) as i32);
                    let (x1, y1) = (
                        ((j + 1) as f64 * CELL_PX) as i32,
                        ((i + 1) as f64 * CELL_PX) as i32,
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
        let centre = |v: usize| -> Option<[f64; 2]> { mt.disks[v].map(|d: Disk| d.center) };
        for e in &g.edges {
            let (Some(a), Some(b)) = (centre(e.from), centre(e.to)) else {
                continue;
            };
            let (pa, pb) = (px(a), px(b));
            let (dx, dy) = ((pb.0 - pa.0) as f64, (pb.1 - pa.1) as f64);
            let len = (dx * dx + dy * dy).sqrt().max(1.0);
            let (ux, uy) = (dx / len, dy / len);
            let (ox, oy) = (-uy * 4.0, ux * 4.0);
            let trim = 0.5 / s * CELL_PX;
            let p0 = (
                (pa.0 as f64 + ux * trim + ox) as i32,
                (pa.1 as f64 + uy * trim + oy) as i32,
            );
            let p1 = (
                (pb.0 as f64 - ux * trim + ox) as i32,
                (pb.1 as f64 - uy * trim + oy) as i32,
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
        // Landmark disks with their names; the source's in green, finals' in gold.
        for (v, d) in mt.disks.iter().enumerate() {
            let Some(d) = d else { continue };
            let fill = if v == g.source {
                RGBColor(60, 170, 80)
            } else if g.is_final(v) {
                RGBColor(230, 170, 20)
            } else {
                RGBColor(70, 120, 220)
            };
            let r = (d.radius / s * CELL_PX).round() as i32;
            let c = px(d.center);
            root.draw(&Circle::new(c, r, fill.mix(0.35).filled()))
                .map_err(err)?;
            root.draw(&Circle::new(c, r, fill.stroke_width(2)))
                .map_err(err)?;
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
