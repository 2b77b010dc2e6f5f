//! A disk in the maze's plane: landmark regions, and the demonstrator's way points.

/// A disk (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disk {
    /// Centre (x, y).
    pub center: [f64; 2],
    /// Radius.
    pub radius: f64,
}

impl Disk {
    /// True if position (x, y) is in the disk.
    pub fn contains(&self, p: &[f64]) -> bool {
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        (dx * dx + dy * dy).sqrt() <= self.radius
    }
}
