//! The point-mass maze family (DiagonalMaze, Maze4x4): Gymnasium-Robotics' PointMaze in pure
//! Rust, equal to MuJoCo 3.x step for step (`reference/point-maze.md`).

pub mod demo;
pub mod disk;
pub mod env;
pub mod map;
pub mod physics;
pub mod recording;

pub use demo::{Demo, Demonstrator};
pub use disk::Disk;
pub use env::PointMaze;
pub use map::{MapError, MazeMap};
pub use physics::{State, Walls};
