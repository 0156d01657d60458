//! The 2D occupancy grid: the planners' map. Row-major cells, row 0 at the
//! grid's lowest world y (so a cell's world position is
//! `origin + (col + 0.5, row + 0.5) * resolution`); written as PNG and as
//! the ROS map_server PGM/YAML pair, where image row 0 is the top.

use serde::{Deserialize, Serialize};

/// What a cell holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cell {
    Free,
    Occupied,
    Unknown,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Cell edge, metres.
    pub resolution_m: f64,
    /// World position of the lower-left corner of cell (0, 0), metres.
    pub origin_world: [f64; 2],
    pub width: usize,
    pub height: usize,
    /// `width * height` cells, row-major from the lowest y.
    pub cells: Vec<Cell>,
}

impl OccupancyGrid {
    /// A grid of `width x height` cells, all `fill`.
    pub fn new(resolution_m: f64, origin_world: [f64; 2], width: usize, height: usize, fill: Cell) -> Self {
        Self { resolution_m, origin_world, width, height, cells: vec![fill; width * height] }
    }

    /// The cell (col, row) that holds a world point, if inside the grid.
    pub fn cell_of(&self, world: [f64; 2]) -> Option<(usize, usize)> {
        let c = ((world[0] - self.origin_world[0]) / self.resolution_m).floor();
        let r = ((world[1] - self.origin_world[1]) / self.resolution_m).floor();
        if c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height {
            Some((c as usize, r as usize))
        } else {
            None
        }
    }

    /// World position of a cell's centre.
    pub fn center_of(&self, col: usize, row: usize) -> [f64; 2] {
        [self.origin_world[0] + (col as f64 + 0.5) * self.resolution_m, self.origin_world[1] + (row as f64 + 0.5) * self.resolution_m]
    }

    pub fn get(&self, col: usize, row: usize) -> Cell {
        self.cells[row * self.width + col]
    }

    pub fn set(&mut self, col: usize, row: usize, cell: Cell) {
        self.cells[row * self.width + col] = cell;
    }

    /// The cell at a world point; outside the grid is `Unknown`.
    pub fn at_world(&self, world: [f64; 2]) -> Cell {
        self.cell_of(world).map_or(Cell::Unknown, |(c, r)| self.get(c, r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_and_world_positions_agree() {
        let mut g = OccupancyGrid::new(0.5, [-2.0, -1.0], 8, 4, Cell::Free);
        assert_eq!(g.cell_of([-2.0, -1.0]), Some((0, 0)));
        assert_eq!(g.cell_of([1.99, 0.99]), Some((7, 3)));
        assert_eq!(g.cell_of([2.0, 0.0]), None);
        assert_eq!(g.center_of(1, 2), [-1.25, 0.25]);
        g.set(1, 2, Cell::Occupied);
        assert_eq!(g.at_world([-1.25, 0.25]), Cell::Occupied);
        assert_eq!(g.at_world([-5.0, 0.0]), Cell::Unknown);
    }
}
