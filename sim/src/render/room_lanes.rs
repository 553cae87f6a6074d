//! The raster's room cells as SIMD lanes: a cell row is [`LANES`] pixels, and every step of its
//! shading — the ray, the face's plane, the tiles, grout, bands and panels, the interpolated
//! smooth fields — and of its development is the same f32 operation on each lane, so the
//! compiler turns a row into vector instructions. On x86-64 CPUs with AVX2 (checked at run
//! time) the same code is compiled for 8-wide registers, elsewhere for the baseline (SSE2's
//! four, or NEON's); both give the same bits, IEEE arithmetic being exact per lane and no
//! operation fused, so frames stay a pure function of (scene, style, noise seed) on any host.
//!
//! What a room pixel is, term for term, is [`Scene::room_colour`]'s (in f32 here; the
//! difference is a pixel flipping across a tile or band edge now and then).

use super::cell::{CELL, Cell};
use super::develop::{Developer, LANES, floor_f32, parity};
use super::scene::Scene;
use super::{Style, View};
use advswarm_agent::camera::PinholeCamera;
use nalgebra::Vector3;

/// Where a cell row's colours go: developed into bytes ([`Bytes`]), or kept linear for the
/// blur ([`Linear`]).
pub(super) trait Sink {
    /// Pixels i0..i0 + n (n ≤ LANES) of one row: lanes 0..n of `rgb`.
    fn put(&mut self, i0: usize, n: usize, rgb: &[[f32; LANES]; 3]);
}

/// RGB8 frame bytes, developed as they are painted.
pub(super) struct Bytes<'a> {
    pub(super) out: &'a mut [u8],
    pub(super) develop: &'a Developer<'a>,
}

impl Sink for Bytes<'_> {
    #[inline(always)]
    fn put(&mut self, i0: usize, n: usize, rgb: &[[f32; LANES]; 3]) {
        let Some(px) = self.out.get_mut(3 * i0..3 * (i0 + n)) else { return };
        if n == LANES {
            self.develop.lanes(rgb, i0, px);
        } else {
            for (j, bytes) in px.chunks_exact_mut(3).enumerate() {
                let colour = [rgb[0][j], rgb[1][j], rgb[2][j]];
                bytes.copy_from_slice(&self.develop.pixel(colour, i0 + j));
            }
        }
    }
}

/// The linear frame the blur reads, one `[r, g, b]` a pixel.
pub(super) struct Linear<'a>(pub(super) &'a mut [[f32; 3]]);

impl Sink for Linear<'_> {
    #[inline(always)]
    fn put(&mut self, i0: usize, n: usize, rgb: &[[f32; LANES]; 3]) {
        let Some(px) = self.0.get_mut(i0..i0 + n) else { return };
        for (j, p) in px.iter_mut().enumerate() {
            *p = [rgb[0][j], rgb[1][j], rgb[2][j]];
        }
    }
}

/// Either sink, chosen per frame (a frame with blur keeps it linear).
pub(super) enum FrameSink<'a> {
    Bytes(Bytes<'a>),
    Linear(Linear<'a>),
}

impl Sink for FrameSink<'_> {
    #[inline(always)]
    fn put(&mut self, i0: usize, n: usize, rgb: &[[f32; LANES]; 3]) {
        match self {
            FrameSink::Bytes(b) => b.put(i0, n, rgb),
            FrameSink::Linear(l) => l.put(i0, n, rgb),
        }
    }
}

/// One frame's room, as lanes need it: per-column and per-row ray terms in f32, the camera and
/// the room's bounds, the style's colours.
pub(super) struct RoomLanes<'a> {
    scene: &'a Scene<'a>,
    o: [f32; 3],
    lo: [f32; 3],
    hi: [f32; 3],
    /// x_u = (u + ½ − c_x) / f_x, padded by a row's lanes past the image.
    xs: Vec<f32>,
    /// R_WC (0, y_v, 1) per row v.
    rows: Vec<[f32; 3]>,
    /// R_WC e_x: d(u, v) = rows[v] + x_u · along_u.
    along_u: [f32; 3],
    w: usize,
    h: usize,
    floor: [[f32; 3]; 2],
    wall: [f32; 3],
    inv_tile: f32,
    /// The floor's shadow casters, in f32 for the lanes.
    casters: Vec<Caster>,
}

/// An occluder as a floor lane's shadow ray sees it: its frame, the ray's direction there.
struct Caster {
    /// The floor rectangle (x0, y0, x1, y1) its shadow can fall in, W.
    rect: [f64; 4],
    centre: [f32; 3],
    /// Rows of R^T: W → box frame.
    to_box: [[f32; 3]; 3],
    half: [f32; 3],
    /// The sun's direction in the box frame, and its reciprocal.
    d: [f32; 3],
    inv_d: [f32; 3],
}

fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl<'a> RoomLanes<'a> {
    pub(super) fn new(
        scene: &'a Scene<'a>,
        style: &Style,
        view: &View,
        c: &PinholeCamera,
        (w, h): (usize, usize),
    ) -> Self {
        let (lo, hi) = scene.room_bounds();
        let xs = (0..w + LANES).map(|u| ((u as f64 + 0.5 - c.cx) / c.fx) as f32).collect();
        let rows = (0..h)
            .map(|v| f32x3(&(view.r_wc * Vector3::new(0.0, (v as f64 + 0.5 - c.cy) / c.fy, 1.0))))
            .collect();
        Self {
            scene,
            o: f32x3(&view.position),
            lo: f32x3(&lo),
            hi: f32x3(&hi),
            xs,
            rows,
            along_u: f32x3(&(view.r_wc * Vector3::x())),
            w,
            h,
            floor: style.floor.map(|c| c.map(|v| v as f32)),
            wall: style.wall.map(|v| v as f32),
            inv_tile: (1.0 / style.tile_m) as f32,
            casters: casters(scene),
        }
    }

    /// Where each lane's ray in the row of `r` (R_WC (0, y_v, 1)) meets the plane of axis `a`
    /// at `k` from the camera.
    #[inline(always)]
    fn row_points(&self, r: &[f32; 3], xs: &[f32], a: usize, k: f32) -> [[f32; LANES]; 3] {
        let (ra, aa) = (r[a], self.along_u[a]);
        let mut p = [[0f32; LANES]; 3];
        for (j, x) in xs.iter().enumerate().take(LANES) {
            let t = k / (ra + aa * x);
            for i in 0..3 {
                p[i][j] = self.o[i] + (r[i] + self.along_u[i] * x) * t;
            }
        }
        p
    }

    /// Paints every cell of `cells` ((gx, gy) and the cell, each wholly on one face with no
    /// object near) into `sink`, by the widest lanes this CPU has.
    pub(super) fn paint(&self, cells: &[(usize, usize, Cell)], sink: &mut impl Sink) {
        #[cfg(test)]
        if PORTABLE_ONLY.get() {
            return self.paint_portable(cells, sink);
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, as checked on the line above.
            unsafe { self.paint_avx2(cells, sink) };
            return;
        }
        self.paint_portable(cells, sink);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn paint_avx2(&self, cells: &[(usize, usize, Cell)], sink: &mut impl Sink) {
        self.paint_portable(cells, sink);
    }

    #[inline(always)]
    fn paint_portable(&self, cells: &[(usize, usize, Cell)], sink: &mut impl Sink) {
        for (gx, gy, cell) in cells {
            self.paint_cell(*gx, *gy, cell, sink);
        }
    }

    /// One cell: its face's plane, light and look once, then row by row.
    #[allow(clippy::needless_range_loop, reason = "lane j indexes several arrays in step")]
    #[inline(always)]
    fn paint_cell(&self, gx: usize, gy: usize, cell: &Cell, sink: &mut impl Sink) {
        let (u0, v0) = (gx * CELL, gy * CELL);
        let n = (u0 + CELL).min(self.w).saturating_sub(u0).min(LANES);
        let v1 = (v0 + CELL).min(self.h);
        let face = cell.face;
        let a = usize::from(face / 2).min(2);
        let bound = if face % 2 == 1 { self.hi[a] } else { self.lo[a] };
        let k = bound - self.o[a];
        let light = self.scene.face_light(face) as f32;
        let c = &cell.corners;
        let corners = [0, 1, 2, 3].map(|i| [c[i][0] as f32, c[i][1] as f32]);
        let Some(xs) = self.xs.get(u0..u0 + LANES) else { return };
        let fy = |v: usize| (v - v0) as f32 / CELL as f32;
        let rows = self.rows.get(v0..v1).unwrap_or_default();
        match face {
            4 => {
                // The casters whose shadow rectangle meets the cell's floor rectangle (the hull
                // of its corners' points); most cells have none.
                let q = &cell.points;
                let lo =
                    |f: fn(&Vector3<f64>) -> f64| q.iter().map(f).fold(f64::INFINITY, f64::min);
                let hi =
                    |f: fn(&Vector3<f64>) -> f64| q.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
                let r = [lo(|p| p.x), lo(|p| p.y), hi(|p| p.x), hi(|p| p.y)];
                let casters: Vec<&Caster> = self
                    .casters
                    .iter()
                    .filter(|c| {
                        c.rect[0] <= r[2]
                            && c.rect[2] >= r[0]
                            && c.rect[1] <= r[3]
                            && c.rect[3] >= r[1]
                    })
                    .collect();
                let shadow_light = self.scene.shadow_light() as f32;
                for (v, r) in (v0..).zip(rows) {
                    let p = self.row_points(r, xs, a, k);
                    let g = row_field(&corners, fy(v), 0);
                    let mut lit = [light; LANES];
                    for caster in &casters {
                        let hit = caster.blocks(&p);
                        for j in 0..LANES {
                            if hit[j] {
                                lit[j] = shadow_light;
                            }
                        }
                    }
                    let mut rgb = [[0f32; LANES]; 3];
                    for j in 0..LANES {
                        let (u, w) = (p[0][j] * self.inv_tile, p[1][j] * self.inv_tile);
                        let (iu, iw) = (floor_f32(u), floor_f32(w));
                        // All ones on odd tiles: picks floor[1]'s bits, else floor[0]'s.
                        let odd = (parity(iu) ^ parity(iw)).wrapping_neg();
                        let (fu, fw) = (u - iu, w - iw);
                        let grout = fu.min(1.0 - fu).min(fw.min(1.0 - fw)) < 0.02;
                        let gain = if grout { 0.55 } else { g[j] } * lit[j];
                        for ch in 0..3 {
                            let [even, odd_tile] = [0, 1].map(|t| self.floor[t][ch].to_bits());
                            rgb[ch][j] = f32::from_bits((even & !odd) | (odd_tile & odd)) * gain;
                        }
                    }
                    sink.put(v * self.w + u0, n, &rgb);
                }
            }
            5 => {
                let rgb = [[0.8 * 0.9 * light; LANES]; 3];
                for v in v0..v1 {
                    sink.put(v * self.w + u0, n, &rgb);
                }
            }
            _ => {
                for (v, r) in (v0..).zip(rows) {
                    let z = self.row_points(r, xs, a, k)[2];
                    let (mottled, panel) =
                        (row_field(&corners, fy(v), 0), row_field(&corners, fy(v), 1));
                    let mut rgb = [[0f32; LANES]; 3];
                    for j in 0..LANES {
                        let band = if z[j] < 0.0 {
                            0.35
                        } else if (1.1..1.25).contains(&z[j]) {
                            0.7
                        } else {
                            1.0
                        };
                        let door = if panel[j] > 0.72 && z[j] < 2.0 { 0.6 } else { 1.0 };
                        let gain = mottled[j] * band * door * light;
                        for ch in 0..3 {
                            rgb[ch][j] = self.wall[ch] * gain;
                        }
                    }
                    sink.put(v * self.w + u0, n, &rgb);
                }
            }
        }
    }
}

#[cfg(test)]
thread_local! {
    /// Tests compare the portable lanes with the widest: set, this thread paints portably.
    pub(super) static PORTABLE_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// A smooth field (index f of the cell's corners: top left, top right, bottom left, bottom
/// right) along the cell row at fy: linear in fx between the row's two ends.
#[inline(always)]
fn row_field(corners: &[[f32; 2]; 4], fy: f32, f: usize) -> [f32; LANES] {
    let left = corners[0][f] + (corners[2][f] - corners[0][f]) * fy;
    let right = corners[1][f] + (corners[3][f] - corners[1][f]) * fy;
    let mut lanes = [0f32; LANES];
    for (j, l) in lanes.iter_mut().enumerate() {
        *l = left + (right - left) * (j as f32 / CELL as f32);
    }
    lanes
}

/// The scene's shadow casters as lanes test them.
fn casters(scene: &Scene) -> Vec<Caster> {
    let (casters, to_sun) = scene.shadow_casters();
    casters
        .iter()
        .map(|(b, rect)| {
            let inv = b.rot.inverse();
            let m = inv.matrix();
            let d = f32x3(&(inv * to_sun));
            Caster {
                rect: *rect,
                centre: f32x3(&b.centre),
                to_box: [0, 1, 2].map(|r| [m[(r, 0)] as f32, m[(r, 1)] as f32, m[(r, 2)] as f32]),
                half: f32x3(&b.half),
                d,
                inv_d: d.map(|x| 1.0 / x),
            }
        })
        .collect()
}

impl Caster {
    /// Whether each lane's floor point p blocks the sun: the ray p + ε ẑ + t · to_sun, t > ε,
    /// meets the box (the ray caster's shadow ray, by the same slab test, in f32).
    #[inline(always)]
    fn blocks(&self, p: &[[f32; LANES]; 3]) -> [bool; LANES] {
        const EPS: f32 = 1e-6;
        let mut hit = [true; LANES];
        let mut t0 = [EPS; LANES];
        let mut t1 = [f32::INFINITY; LANES];
        for a in 0..3 {
            let m = self.to_box[a];
            for j in 0..LANES {
                let w = [
                    p[0][j] - self.centre[0],
                    p[1][j] - self.centre[1],
                    p[2][j] + EPS - self.centre[2],
                ];
                let o = m[0] * w[0] + m[1] * w[1] + m[2] * w[2];
                if self.d[a].abs() < 1e-12 {
                    hit[j] &= o.abs() <= self.half[a];
                } else {
                    let near = (-self.half[a] - o) * self.inv_d[a];
                    let far = (self.half[a] - o) * self.inv_d[a];
                    t0[j] = t0[j].max(near.min(far));
                    t1[j] = t1[j].min(near.max(far));
                }
            }
        }
        let [x0, y0, x1, y1] = self.rect.map(|v| v as f32);
        let mut out = [false; LANES];
        for j in 0..LANES {
            // The ray caster tests only points in the shadow's rectangle.
            let (x, y) = (p[0][j], p[1][j]);
            let inside = x >= x0 && x <= x1 && y >= y0 && y <= y1;
            out[j] = inside && hit[j] && t0[j] <= t1[j] && t0[j] > EPS;
        }
        out
    }
}
