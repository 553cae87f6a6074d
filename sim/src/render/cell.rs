//! The raster's unit of work: a cell of CELL × CELL pixels on one face of the room, whose
//! texture's smooth parts are interpolated from its corners (`raster.rs` finds the cells,
//! `room_lanes.rs` paints a row of one as SIMD lanes).

use super::develop::LANES;
use nalgebra::Vector3;

/// Pixels between two samples of the texture's smooth parts, each way: one cell.
pub(super) const CELL: usize = 8;
// A cell row is one set of lanes.
const _: () = assert!(CELL == LANES);

/// A cell on one face: the face and the smooth parts at its corners (top left, top right,
/// bottom left, bottom right).
pub(super) struct Cell {
    pub(super) face: u8,
    pub(super) corners: [[f64; 2]; 4],
    /// The corners' W points: the cell's part of its face lies in their convex hull.
    pub(super) points: [Vector3<f64>; 4],
}

impl Cell {
    /// The smooth parts at (fx, fy) of the cell, bilinear.
    #[inline(always)]
    pub(super) fn fields(&self, fx: f64, fy: f64) -> [f64; 2] {
        let [a, b, c, d] = self.corners;
        let mix = |n: usize| {
            let top = a[n] + (b[n] - a[n]) * fx;
            let bottom = c[n] + (d[n] - c[n]) * fx;
            top + (bottom - top) * fy
        };
        [mix(0), mix(1)]
    }
}
