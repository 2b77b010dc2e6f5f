//! Maze maps: a grid of wall and free cells, built from text or by the paper's rules
//! (`point-maze.md`: 5×5-cell rooms with 1-cell walls, pitch 6; 1-cell doors at wall midpoints).

use crate::env::config::{MazeLayout, MazeLocation};

/// Cells per room side plus one wall (the paper's room pitch).
pub const ROOM_PITCH: usize = 6;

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
        "{n} rooms per side is more than the {MAX_ROOMS} a generated layout may have (its map would hold {} cells)",
        (ROOM_PITCH as u128 * *n as u128 + 1).pow(2)
    )]
    TooManyRooms {
        /// Rooms per side.
        n: usize,
    },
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
        })
    }

    /// From a 0/1 grid (1 = wall), as in Gymnasium-Robotics' `maze_map`.
    pub fn from_grid(grid: &[Vec<u8>]) -> Self {
        MazeMap {
            rows: grid.len(),
            cols: grid.first().map_or(0, Vec::len),
            wall: grid.iter().flatten().map(|&c| c != 0).collect(),
            rooms: None,
        }
    }

    /// N×N rooms where `exists(r, c)`; every wall shared by two existing rooms gets a door at
    /// its midpoint; everything outside the rooms is wall.
    pub fn rooms(n: usize, exists: impl Fn(usize, usize) -> bool) -> Self {
        let size = ROOM_PITCH * n + 1;
        let mut wall = vec![true; size * size];
        let mut open = |i: usize, j: usize| wall[i * size + j] = false;
        for r in 0..n {
            for c in 0..n {
                if !exists(r, c) {
                    continue;
                }
                for i in 1..ROOM_PITCH {
                    for j in 1..ROOM_PITCH {
                        open(ROOM_PITCH * r + i, ROOM_PITCH * c + j);
                    }
                }
                let mid = ROOM_PITCH / 2;
                if c + 1 < n && exists(r, c + 1) {
                    open(ROOM_PITCH * r + mid, ROOM_PITCH * (c + 1));
                }
                if r + 1 < n && exists(r + 1, c) {
                    open(ROOM_PITCH * (r + 1), ROOM_PITCH * c + mid);
                }
            }
        }
        MazeMap {
            rows: size,
            cols: size,
            wall,
            rooms: Some(n),
        }
    }

    /// The paper's DiagonalMaze: room (r, c) exists iff |r + c − (N − 1)| ≤ 1.
    pub fn diagonal(n: usize) -> Self {
        Self::rooms(n, |r, c| (r + c).abs_diff(n - 1) <= 1)
    }

    /// N×N rooms, all of them, every pair of 4-adjacent rooms joined (the Maze4x4 family).
    pub fn room_grid(n: usize) -> Self {
        Self::rooms(n, |_, _| true)
    }

    /// The map a task's layout describes.
    pub fn from_layout(layout: &MazeLayout) -> Result<Self, MapError> {
        let map = match layout {
            MazeLayout::Diagonal(0) | MazeLayout::RoomGrid(0) => return Err(MapError::NoRoom),
            MazeLayout::Diagonal(n) | MazeLayout::RoomGrid(n) if *n > MAX_ROOMS => {
                return Err(MapError::TooManyRooms { n: *n });
            }
            MazeLayout::Map(rows)
                if rows.len() > MAX_CELLS || rows.iter().any(|r| r.chars().count() > MAX_CELLS) =>
            {
                return Err(MapError::TooLarge);
            }
            MazeLayout::Diagonal(n) => Self::diagonal(*n),
            MazeLayout::RoomGrid(n) => Self::room_grid(*n),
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

    /// The cell (i, j) of room (r, c) 's centre.
    pub fn room_cell(r: usize, c: usize) -> (usize, usize) {
        (
            ROOM_PITCH * r + ROOM_PITCH / 2,
            ROOM_PITCH * c + ROOM_PITCH / 2,
        )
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
                    let (i, j) = Self::room_cell(r, c);
                    if self.is_wall(i, j) {
                        return Err(MapError::RoomIsWall { room: [r, c] });
                    }
                    (i, j)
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
