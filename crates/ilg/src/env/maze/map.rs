//! Maze maps: a grid of wall and free cells, built from text or by the paper's rules
//! (`point-maze.md`: 5×5-cell rooms with 1-cell walls, pitch 6; 1-cell doors at wall midpoints).

use crate::env::config::{MazeLayout, MazeLocation, MazeSpec};

/// Cells per room side plus one wall (the paper's room pitch).
pub const ROOM_PITCH: usize = 6;

/// The open cells of a generated room's side, and of a door: the paper's 5 and 1 by default
/// (`room_cells`, `door_cells` in `[env.point-maze]`). A door is centred on its wall, so the
/// two have the same parity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoomShape {
    /// Open cells per room side.
    pub cells: usize,
    /// Open cells of a door.
    pub door: usize,
}

impl Default for RoomShape {
    fn default() -> Self {
        RoomShape {
            cells: ROOM_PITCH - 1,
            door: 1,
        }
    }
}

impl RoomShape {
    /// Cells from one room's start to the next (open cells plus one wall).
    pub fn pitch(&self) -> usize {
        self.cells + 1
    }
}

/// Open cells a generated room's side may have at most.
pub const MAX_ROOM_CELLS: usize = 64;

/// A maze map: `rows × cols` cells, row 0 at the top (+y), each a wall or free.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MazeMap {
    /// Number of cell rows.
    pub rows: usize,
    /// Number of cell columns.
    pub cols: usize,
    /// Row-major: true where the cell is a wall.
    pub wall: Vec<bool>,
    /// For generated maps, rooms per side (None for text maps).
    pub rooms: Option<usize>,
    /// For generated maps, the rooms' and doors' widths.
    pub shape: RoomShape,
}

/// Rooms per side a generated layout may have at most (its map is 6·n + 1 cells square;
/// the paper's largest is 7).
pub const MAX_ROOMS: usize = 256;
/// Rows or columns a text map may have at most.
pub const MAX_CELLS: usize = 4096;

/// Why a maze map or a location in it is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// A generated layout of 0 rooms per side.
    #[error("a generated layout needs at least 1 room per side")]
    NoRoom,
    /// A map without cells.
    #[error("the map is empty")]
    Empty,
    /// A generated layout too large to build.
    #[error(
        "{n} rooms per side of {cells} cells is more than a generated layout may have (at most {MAX_ROOMS} rooms and {MAX_CELLS} cells per side; this map would have {} cells per side)",
        (*cells as u128 + 1) * *n as u128 + 1
    )]
    TooManyRooms {
        /// Rooms per side.
        n: usize,
        /// Open cells per room side.
        cells: usize,
    },
    /// Room or door widths that do not make a map.
    #[error(
        "room_cells = {cells}, door_cells = {door}: need 1 ≤ door_cells ≤ room_cells ≤ {MAX_ROOM_CELLS}, both odd or both even (a door is centred on its wall)"
    )]
    BadShape {
        /// Open cells per room side.
        cells: usize,
        /// Open cells of a door.
        door: usize,
    },
    /// Room or door widths given for a text map.
    #[error("room_cells and door_cells shape generated layouts; a text map draws its own rooms")]
    ShapeOfText,
    /// A text map too large to build.
    #[error("a text map may have at most {MAX_CELLS} rows and {MAX_CELLS} columns")]
    TooLarge,
    /// A text map's rows differ in length.
    #[error("map row {row} has {cells} cells, row 0 has {expected}")]
    RaggedRow {
        /// The row.
        row: usize,
        /// Its cells.
        cells: usize,
        /// Row 0's cells.
        expected: usize,
    },
    /// A text map holds something other than walls and free cells.
    #[error("map row {row} has {ch:?}: use '#' or '.'")]
    BadCell {
        /// The row.
        row: usize,
        /// The character.
        ch: char,
    },
    /// A room named in a text map.
    #[error("room {room:?}: a text map has no rooms; use `cell`")]
    NoRooms {
        /// The room.
        room: [usize; 2],
    },
    /// A room outside the grid.
    #[error("room {room:?} is outside the {n}×{n} room grid")]
    RoomOutside {
        /// The room.
        room: [usize; 2],
        /// Rooms per side.
        n: usize,
    },
    /// A room that the layout walls up.
    #[error("room {room:?} is not a room of this maze (all wall)")]
    RoomIsWall {
        /// The room.
        room: [usize; 2],
    },
    /// A cell outside the map.
    #[error("cell {cell:?} is outside the {rows}×{cols} map")]
    CellOutside {
        /// The cell.
        cell: [usize; 2],
        /// Map rows.
        rows: usize,
        /// Map columns.
        cols: usize,
    },
    /// A wall cell.
    #[error("cell {cell:?} is a wall")]
    CellIsWall {
        /// The cell.
        cell: [usize; 2],
    },
}

impl MazeMap {
    /// Parses text rows, `#` wall and `.` free (rows must be equally long).
    pub fn from_text(rows: &[impl AsRef<str>]) -> Result<Self, MapError> {
        let cols = rows.first().map_or(0, |r| r.as_ref().chars().count());
        let mut wall = Vec::with_capacity(rows.len() * cols);
        for (i, r) in rows.iter().enumerate() {
            let r = r.as_ref();
            if r.chars().count() != cols {
                return Err(MapError::RaggedRow {
                    row: i,
                    cells: r.chars().count(),
                    expected: cols,
                });
            }
            for c in r.chars() {
                match c {
                    '#' => wall.push(true),
                    '.' => wall.push(false),
                    other => return Err(MapError::BadCell { row: i, ch: other }),
                }
            }
        }
        Ok(MazeMap {
            rows: rows.len(),
            cols,
            wall,
            rooms: None,
            shape: RoomShape::default(),
        })
    }

    /// From a 0/1 grid (1 = wall), as in Gymnasium-Robotics' `maze_map`.
    pub fn from_grid(grid: &[Vec<u8>]) -> Self {
        MazeMap {
            rows: grid.len(),
            cols: grid.first().map_or(0, Vec::len),
            wall: grid.iter().flatten().map(|&c| c != 0).collect(),
            rooms: None,
            shape: RoomShape::default(),
        }
    }

    /// N×N rooms of the paper's shape where `exists(r, c)`; every wall shared by two existing
    /// rooms gets a door at its midpoint; everything outside the rooms is wall.
    pub fn rooms(n: usize, exists: impl Fn(usize, usize) -> bool) -> Self {
        Self::rooms_of(n, RoomShape::default(), exists)
    }

    /// N×N rooms of `shape` where `exists(r, c)`; doors centred on the shared walls.
    pub fn rooms_of(n: usize, shape: RoomShape, exists: impl Fn(usize, usize) -> bool) -> Self {
        let pitch = shape.pitch();
        let size = pitch * n + 1;
        let mut wall = vec![true; size * size];
        let mut open = |i: usize, j: usize| wall[i * size + j] = false;
        let door = 1 + (shape.cells - shape.door) / 2..1 + (shape.cells + shape.door) / 2;
        for r in 0..n {
            for c in 0..n {
                if !exists(r, c) {
                    continue;
                }
                for i in 1..pitch {
                    for j in 1..pitch {
                        open(pitch * r + i, pitch * c + j);
                    }
                }
                for d in door.clone() {
                    if c + 1 < n && exists(r, c + 1) {
                        open(pitch * r + d, pitch * (c + 1));
                    }
                    if r + 1 < n && exists(r + 1, c) {
                        open(pitch * (r + 1), pitch * c + d);
                    }
                }
            }
        }
        MazeMap {
            rows: size,
            cols: size,
            wall,
            rooms: Some(n),
            shape,
        }
    }

    /// The paper's DiagonalMaze: room (r, c) exists iff |r + c − (N − 1)| ≤ 1.
    pub fn diagonal(n: usize) -> Self {
        Self::diagonal_of(n, RoomShape::default())
    }

    /// The DiagonalMaze with rooms and doors of `shape`.
    pub fn diagonal_of(n: usize, shape: RoomShape) -> Self {
        Self::rooms_of(n, shape, |r, c| (r + c).abs_diff(n - 1) <= 1)
    }

    /// N×N rooms, all of them, every pair of 4-adjacent rooms joined (the Maze4x4 family).
    pub fn room_grid(n: usize) -> Self {
        Self::rooms(n, |_, _| true)
    }

    /// The map a task's layout describes, with the paper's room shape.
    pub fn from_layout(layout: &MazeLayout) -> Result<Self, MapError> {
        Self::from_layout_of(layout, RoomShape::default())
    }

    /// The map of a task's `[env.point-maze]` section (layout, room and door widths).
    pub fn from_spec(spec: &MazeSpec) -> Result<Self, MapError> {
        let shape = RoomShape {
            cells: spec.room_cells,
            door: spec.door_cells,
        };
        if matches!(spec.layout, MazeLayout::Map(_)) && shape != RoomShape::default() {
            return Err(MapError::ShapeOfText);
        }
        Self::from_layout_of(&spec.layout, shape)
    }

    /// The map `layout` describes, generated rooms of `shape`.
    pub fn from_layout_of(layout: &MazeLayout, shape: RoomShape) -> Result<Self, MapError> {
        let (cells, door) = (shape.cells, shape.door);
        if door == 0 || door > cells || cells > MAX_ROOM_CELLS || (cells - door) % 2 != 0 {
            return Err(MapError::BadShape { cells, door });
        }
        let map = match layout {
            MazeLayout::Diagonal(0) | MazeLayout::RoomGrid(0) => return Err(MapError::NoRoom),
            MazeLayout::Diagonal(n) | MazeLayout::RoomGrid(n)
                if *n > MAX_ROOMS || shape.pitch() * *n + 1 > MAX_CELLS =>
            {
                return Err(MapError::TooManyRooms { n: *n, cells });
            }
            MazeLayout::Map(rows)
                if rows.len() > MAX_CELLS || rows.iter().any(|r| r.chars().count() > MAX_CELLS) =>
            {
                return Err(MapError::TooLarge);
            }
            MazeLayout::Diagonal(n) => Self::diagonal_of(*n, shape),
            MazeLayout::RoomGrid(n) => Self::rooms_of(*n, shape, |_, _| true),
            MazeLayout::Map(rows) => Self::from_text(rows)?,
        };
        if map.rows == 0 || map.cols == 0 {
            return Err(MapError::Empty);
        }
        Ok(map)
    }

    /// True if cell (i, j) is a wall; cells outside the map count as walls.
    pub fn is_wall(&self, i: usize, j: usize) -> bool {
        i >= self.rows || j >= self.cols || self.wall[i * self.cols + j]
    }

    /// Centre of cell (i, j) in metres: x = (j + ½)s − W·s/2, y = L·s/2 − (i + ½)s.
    pub fn cell_center(&self, i: usize, j: usize, s: f64) -> [f64; 2] {
        [
            (j as f64 + 0.5) * s - self.cols as f64 * s / 2.0,
            self.rows as f64 * s / 2.0 - (i as f64 + 0.5) * s,
        ]
    }

    /// The cell (i, j) of room (r, c)'s centre, in the paper's room shape.
    pub fn room_cell(r: usize, c: usize) -> (usize, usize) {
        (
            ROOM_PITCH * r + ROOM_PITCH / 2,
            ROOM_PITCH * c + ROOM_PITCH / 2,
        )
    }

    /// Room (r, c)'s centre as a (fractional, for an even room width) cell index pair, in this
    /// map's room shape.
    fn room_centre(&self, r: usize, c: usize) -> (f64, f64) {
        let (p, half) = (
            self.shape.pitch() as f64,
            (self.shape.cells - 1) as f64 / 2.0,
        );
        (p * r as f64 + 1.0 + half, p * c as f64 + 1.0 + half)
    }

    /// The position (metres) of a location, or an error if it is a wall or not a room.
    pub fn locate(&self, loc: &MazeLocation, s: f64) -> Result<[f64; 2], MapError> {
        let (i, j) = match *loc {
            MazeLocation::Room([r, c]) => match self.rooms {
                None => {
                    return Err(MapError::NoRooms { room: [r, c] });
                }
                Some(n) if r >= n || c >= n => {
                    return Err(MapError::RoomOutside { room: [r, c], n });
                }
                Some(_) => {
                    let (fi, fj) = self.room_centre(r, c);
                    if self.is_wall(fi as usize, fj as usize) {
                        return Err(MapError::RoomIsWall { room: [r, c] });
                    }
                    // x = (j + ½)s − W·s/2, y = L·s/2 − (i + ½)s at the fractional centre.
                    return Ok([
                        (fj + 0.5) * s - self.cols as f64 * s / 2.0,
                        self.rows as f64 * s / 2.0 - (fi + 0.5) * s,
                    ]);
                }
            },
            MazeLocation::Cell([i, j]) => {
                if i >= self.rows || j >= self.cols {
                    return Err(MapError::CellOutside {
                        cell: [i, j],
                        rows: self.rows,
                        cols: self.cols,
                    });
                }
                if self.is_wall(i, j) {
                    return Err(MapError::CellIsWall { cell: [i, j] });
                }
                (i, j)
            }
        };
        Ok(self.cell_center(i, j, s))
    }

    /// The map as text rows, `#` wall and `.` free.
    pub fn to_text(&self) -> Vec<String> {
        (0..self.rows)
            .map(|i| {
                (0..self.cols)
                    .map(|j| if self.is_wall(i, j) { '#' } else { '.' })
                    .collect()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The figure in `reference/point-maze.md`, with the S/1/G markers as free cells.
    const DIAGONAL_3X3: &str = "\
###################
#######.....#.....#
#######.....#.....#
#######........G..#
#######.....#.....#
#######.....#.....#
#########.#####.###
#.....#.....#.....#
#.....#.....#.....#
#........1........#
#.....#.....#.....#
#.....#.....#.....#
###.#####.#########
#.....#.....#######
#.....#.....#######
#..S........#######
#.....#.....#######
#.....#.....#######
###################";

    #[test]
    fn generated_diagonal_3x3_equals_the_reference_figure() {
        let figure: Vec<String> = DIAGONAL_3X3
            .lines()
            .map(|l| l.replace(['S', '1', 'G'], "."))
            .collect();
        assert_eq!(MazeMap::diagonal(3).to_text(), figure);
        // The markers sit at the room centres of (2,0), (1,1), (0,2).
        for (mark, (r, c)) in [('S', (2, 0)), ('1', (1, 1)), ('G', (0, 2))] {
            let (i, j) = MazeMap::room_cell(r, c);
            assert_eq!(
                DIAGONAL_3X3.lines().nth(i).unwrap().chars().nth(j),
                Some(mark)
            );
        }
    }

    /// Wider rooms and doors of any width keep the map's symmetry: the middle room of the 3x3
    /// diagonal maze is centred at the origin, its doors centred on their walls; the paper's
    /// shape is the default.
    #[test]
    fn room_and_door_widths_shape_generated_maps() {
        let d = MazeLayout::Diagonal(3);
        assert_eq!(
            MazeMap::from_layout_of(&d, RoomShape::default()).unwrap(),
            MazeMap::diagonal(3)
        );
        for (cells, door) in [(5, 1), (5, 3), (6, 2), (10, 2), (12, 2), (6, 6)] {
            let m = MazeMap::from_layout_of(&d, RoomShape { cells, door }).unwrap();
            let p = cells + 1;
            assert_eq!(m.rows, 3 * p + 1);
            let c = m.locate(&MazeLocation::Room([1, 1]), 0.3).unwrap();
            assert!(
                c[0].abs() < 1e-12 && c[1].abs() < 1e-12,
                "{cells}/{door}: {c:?}"
            );
            // The wall between rooms (1,0) and (1,1) at column p: open exactly `door` cells,
            // symmetric about the room's middle row.
            let open: Vec<usize> = (p + 1..2 * p).filter(|&i| !m.is_wall(i, p)).collect();
            assert_eq!(open.len(), door, "{cells}/{door}");
            assert_eq!(
                open[0] - (p + 1),
                2 * p - 1 - open[door - 1],
                "{cells}/{door}"
            );
            // Room (2,0)'s centre is free and one room pitch down-left of (1,1)'s.
            let s = m.locate(&MazeLocation::Room([2, 0]), 0.3).unwrap();
            assert!((s[0] + p as f64 * 0.3).abs() < 1e-12 && (s[1] + p as f64 * 0.3).abs() < 1e-12);
        }
        for (cells, door) in [(5, 2), (6, 1), (5, 0), (4, 6), (65, 1)] {
            assert_eq!(
                MazeMap::from_layout_of(&d, RoomShape { cells, door }),
                Err(MapError::BadShape { cells, door })
            );
        }
        let big =
            MazeMap::from_layout_of(&MazeLayout::Diagonal(100), RoomShape { cells: 64, door: 2 });
        assert!(matches!(
            big,
            Err(MapError::TooManyRooms { n: 100, cells: 64 })
        ));
    }

    #[test]
    fn room_grid_joins_every_adjacent_pair() {
        let m = MazeMap::room_grid(4);
        assert_eq!((m.rows, m.cols), (25, 25));
        for r in 0..4 {
            for k in 0..3 {
                let (i, j) = MazeMap::room_cell(r, k);
                assert!(!m.is_wall(i, j + 3), "door right of room ({r},{k})");
                let (i, j) = MazeMap::room_cell(k, r);
                assert!(!m.is_wall(i + 3, j), "door below room ({k},{r})");
            }
        }
        let free = m.wall.iter().filter(|w| !**w).count();
        assert_eq!(free, 16 * 25 + 24, "16 rooms of 25 cells and 24 doors");
    }

    #[test]
    fn cell_centres_follow_gymnasium() {
        let m = MazeMap::diagonal(3);
        // Start room centre of the fixture A1: cell (15, 3) at s = 0.6 is (-3.6, -3.6).
        let [x, y] = m.cell_center(15, 3, 0.6);
        assert!(
            (x + 3.6).abs() < 1e-12 && (y + 3.6).abs() < 1e-12,
            "{x} {y}"
        );
    }
}
