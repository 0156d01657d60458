//! Synthetic occupancy grids for tests and benchmarks: shapes whose answers
//! are known (corridors, a plus, a walled-in room) and a campus-like map.

use sheepdog_localization::{Cell, OccupancyGrid};

/// Frees the axis-aligned rectangle [x0, x1] x [y0, y1] (metres) of a grid.
pub fn free_rect(grid: &mut OccupancyGrid, x0: f64, y0: f64, x1: f64, y1: f64, cell: Cell) {
    for r in 0..grid.height {
        for c in 0..grid.width {
            let p = grid.center_of(c, r);
            if p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1 {
                grid.set(c, r, cell);
            }
        }
    }
}

/// A 120 m x 80 m campus at 0.1 m: 3 m corridors along y = 10, 40, 70 m
/// (x 5..115 m) and x = 10, 60, 110 m (y 5..75 m), nine junctions, and a
/// 30 m x 24 m square around (60, 40) m with 0.6 m pillars every 6 m;
/// everything else occupied.
pub fn campus_like_grid() -> OccupancyGrid {
    let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 1200, 800, Cell::Occupied);
    for y in [10.0, 40.0, 70.0] {
        free_rect(&mut g, 5.0, y - 1.5, 115.0, y + 1.5, Cell::Free);
    }
    for x in [10.0, 60.0, 110.0] {
        free_rect(&mut g, x - 1.5, 5.0, x + 1.5, 75.0, Cell::Free);
    }
    free_rect(&mut g, 45.0, 28.0, 75.0, 52.0, Cell::Free);
    for px in [48.0, 54.0, 66.0, 72.0] {
        for py in [31.0, 37.0, 43.0, 49.0] {
            free_rect(&mut g, px - 0.3, py - 0.3, px + 0.3, py + 0.3, Cell::Occupied);
        }
    }
    g
}

/// A plus-shaped corridor: two 2 m wide, 20 m long corridors crossing at
/// (10, 10) m on a 20 m x 20 m grid at 0.1 m.
pub fn plus_grid() -> OccupancyGrid {
    let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 200, 200, Cell::Occupied);
    free_rect(&mut g, 1.0, 9.0, 19.0, 11.0, Cell::Free);
    free_rect(&mut g, 9.0, 1.0, 11.0, 19.0, Cell::Free);
    g
}
