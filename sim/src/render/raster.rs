//! The raster engine (`[perception.render] engine = "raster"`): the ray caster's frame for a
//! fraction of its work, with the same labels.
//!
//! Most of a frame is room — floor, walls, ceiling — and the room is one box seen from inside:
//! a pixel's ray direction is affine in its column (one multiply-add per axis from the row's
//! start), every face's Lambert term is a constant of the frame, and only floor points inside an
//! occluder's shadow rectangle test the sun. The frame is walked in 8×8 cells; a cell whose four
//! corners meet one face lies wholly on it (a face's pixels are the convex projection of a
//! rectangle), so its pixels take that face's plane and interpolate the texture's smooth parts
//! (value noise) from the corners, keeping the sharp ones (tiles, grout, bands, panel edges) per
//! pixel. Those cells with no object near — most of a frame — are painted as SIMD lanes, a cell
//! row at a time (`room_lanes.rs`, f32). The pixels inside an object's screen rectangle (the part in front of the camera
//! projected, one pixel of margin) go through the ray caster's own trace and shading, so which
//! object each pixel shows — and with it every label's visible pixel count — is the ray
//! caster's exactly; so are the four-ray silhouettes, which lie there. Development (exposure,
//! sensor noise, sRGB: `develop.rs`) is both engines' one, as each pixel or lane row is shaded
//! (with blur, after a blurred f32 frame). A frame is still a pure function of (scene, style,
//! noise seed), whichever lanes the CPU has.

use super::cell::{CELL, Cell};
use super::develop::{Developer, LANES};
use super::geometry::Ray;
use super::room_lanes::{Bytes, FrameSink, Linear, RoomLanes, Sink};
use super::scene::{ObjectId, Scene};
use super::{Frame, Label, Renderer, View};
use advswarm_agent::camera::PinholeCamera;
use nalgebra::Vector3;

/// A pixel's object in the raster's id buffer: 0 room, 1 landmark, 2 + j drone j.
type Code = u16;

fn code(id: ObjectId) -> Code {
    match id {
        ObjectId::Room => 0,
        ObjectId::Landmark => 1,
        // render_raster hands a frame of more drones to the ray caster.
        ObjectId::Drone(j) => 2 + j.min(usize::from(Code::MAX) - 2) as Code,
    }
}

impl Renderer {
    /// [`Renderer::render`] by the raster engine.
    #[allow(clippy::needless_range_loop, reason = "ch is a colour channel, not just an index")]
    pub(super) fn render_raster(
        &self,
        scene: &Scene,
        frame: &Frame,
        out: &mut Vec<u8>,
    ) -> Vec<Label> {
        let Frame { view, style, noise_seed } = *frame;
        if scene.drones().len() + 2 > usize::from(Code::MAX) {
            // More drones than the id buffer tells apart: the ray caster's labels need them all.
            return self.render_raycast(scene, frame, out);
        }
        let (w, h) = self.size();
        let (w, h) = (w as usize, h as usize);
        // Where each object can show: an object wholly behind the camera nowhere, one that
        // straddles its plane only where its part in front projects.
        const EMPTY: [f64; 4] =
            [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        let rects: Vec<[f64; 4]> = scene
            .visible_rects(&self.camera, view)
            .into_iter()
            .map(|r| r.unwrap_or(EMPTY))
            .collect();
        let c = &self.camera;
        let (lo, hi) = scene.room_bounds();
        let room = RoomView { scene, o: view.position, lo, hi };
        let grid = Grid::sample(&room, view, c, w, h);
        let window = Window::around(&rects, w, h);
        let mut ids: Vec<Code> = vec![0; window.len()];
        let develop = Developer::new(&self.srgb, style, noise_seed);
        // Without blur a pixel is developed as soon as it is shaded; with blur the frame is
        // kept linear, blurred, then developed.
        let blurred = style.blur_px > 0;
        let mut linear = if blurred { vec![[0f32; 3]; w * h] } else { Vec::new() };
        out.clear();
        out.resize(w * h * 3, 0);
        let (uniform, rest) = partition_cells(&grid, &rects, w, h);
        let mut sink = if blurred {
            FrameSink::Linear(Linear(&mut linear))
        } else {
            FrameSink::Bytes(Bytes { out: out.as_mut_slice(), develop: &develop })
        };
        RoomLanes::new(scene, style, view, c, (w, h)).paint(&uniform, &mut sink);
        let all_rects: Vec<Option<[f64; 4]>> = rects.iter().copied().map(Some).collect();
        let pixels = PixelPass::new(self, &room, view, &rects, &all_rects, &window, (w, h));
        pixels.paint(rest, &mut ids, &mut sink);
        // The ray caster's four-ray silhouettes: only where ids differ, all inside the window.
        if self.cfg.antialias {
            for (u, v) in window.edges(&ids) {
                let colour = self.silhouette(scene, view, &all_rects, u, v);
                let mut rgb = [[0f32; LANES]; 3];
                for ch in 0..3 {
                    rgb[ch][0] = colour[ch] as f32;
                }
                sink.put(v * w + u, 1, &rgb);
            }
        }
        let labels = self.labels_from_counts(scene, view, &count(&ids, scene.drones().len()));
        if blurred {
            super::box_blur(&mut linear, w, h, style.blur_px as usize);
            develop.frame(&linear, out);
        }
        labels
    }
}

/// A grid cell's pixels (u0, v0, u1, v1), end exclusive: CELL × CELL, clipped to the image.
type Bounds = (usize, usize, usize, usize);

/// Pixels of cell (gx, gy) of a `w` × `h` image.
#[inline(always)]
fn cell_bounds(gx: usize, gy: usize, w: usize, h: usize) -> Bounds {
    let (u0, v0) = (gx * CELL, gy * CELL);
    (u0, v0, (u0 + CELL).min(w), (v0 + CELL).min(h))
}

/// Whether object rectangle `r` meets the pixels `(u0, v0, u1, v1)`.
#[inline(always)]
fn meets(r: &[f64; 4], (u0, v0, u1, v1): Bounds) -> bool {
    r[0] <= u1 as f64 && r[2] >= u0 as f64 && r[1] <= v1 as f64 && r[3] >= v0 as f64
}

/// A grid cell by its column and row, with its face when its corners are on one.
type GridCell = (usize, usize, Option<Cell>);

/// The frame's cells split for painting: those wholly on one face with no object rectangle
/// near — most of a frame — for the lanes, and the rest for the pixel by pixel pass.
fn partition_cells(
    grid: &Grid,
    rects: &[[f64; 4]],
    w: usize,
    h: usize,
) -> (Vec<(usize, usize, Cell)>, Vec<GridCell>) {
    let (mut uniform, mut rest) = (Vec::new(), Vec::new());
    for gy in 0..h.div_ceil(CELL) {
        for gx in 0..w.div_ceil(CELL) {
            match grid.cell(gx, gy) {
                Some(cell) if !rects.iter().any(|r| meets(r, cell_bounds(gx, gy, w, h))) => {
                    uniform.push((gx, gy, cell))
                }
                cell => rest.push((gx, gy, cell)),
            }
        }
    }
    (uniform, rest)
}

/// The pixel by pixel pass over the cells the lanes leave: the ray caster's trace and shading
/// inside the object rectangles, the room's face (interpolated over a one-face cell) elsewhere.
struct PixelPass<'a> {
    renderer: &'a Renderer,
    room: &'a RoomView<'a>,
    view: &'a View,
    rects: &'a [[f64; 4]],
    /// `rects` as the ray caster's trace takes them.
    all_rects: &'a [Option<[f64; 4]>],
    window: &'a Window,
    /// d(u, v) = R_WC (x_u, y_v, 1) = row(v) + x_u · R_WC e_x.
    along_u: Vector3<f64>,
    /// x_u of every column.
    xs: Vec<f64>,
    /// row(v) of every row.
    rows: Vec<Vector3<f64>>,
    /// The image's width (the sink's row stride).
    w: usize,
}

impl<'a> PixelPass<'a> {
    /// The pass for one frame of a `w` × `h` image seen from `view`, with its rays.
    fn new(
        renderer: &'a Renderer,
        room: &'a RoomView<'a>,
        view: &'a View,
        rects: &'a [[f64; 4]],
        all_rects: &'a [Option<[f64; 4]>],
        window: &'a Window,
        (w, h): (usize, usize),
    ) -> Self {
        let c = &renderer.camera;
        let along_u = view.r_wc * Vector3::x();
        let xs: Vec<f64> = (0..w).map(|u| (u as f64 + 0.5 - c.cx) / c.fx).collect();
        let rows: Vec<Vector3<f64>> = (0..h)
            .map(|v| view.r_wc * Vector3::new(0.0, (v as f64 + 0.5 - c.cy) / c.fy, 1.0))
            .collect();
        Self { renderer, room, view, rects, all_rects, window, along_u, xs, rows, w }
    }

    /// Paints every cell of `rest` into `sink`, a cell row at a time, and writes the object
    /// each traced pixel shows into `ids`.
    fn paint(&self, rest: Vec<GridCell>, ids: &mut [Code], sink: &mut impl Sink) {
        let h = self.rows.len();
        let mut near: Vec<[f64; 4]> = Vec::with_capacity(self.rects.len());
        for (gx, gy, cell) in rest {
            let bounds = cell_bounds(gx, gy, self.w, h);
            // The rectangles this cell meets.
            near.clear();
            near.extend(self.rects.iter().copied().filter(|r| meets(r, bounds)));
            self.paint_cell(bounds, &cell, &near, ids, sink);
        }
    }

    /// Paints the pixels `bounds` of one cell, `near` the object rectangles it meets.
    #[inline(always)]
    #[allow(clippy::needless_range_loop, reason = "u, v are pixel coordinates, not just indices")]
    fn paint_cell(
        &self,
        (u0, v0, u1, v1): Bounds,
        cell: &Option<Cell>,
        near: &[[f64; 4]],
        ids: &mut [Code],
        sink: &mut impl Sink,
    ) {
        for v in v0..v1 {
            let y = v as f64 + 0.5;
            let fy = (v - v0) as f64 / CELL as f64;
            let mut rgb = [[0f32; LANES]; 3];
            for u in u0..u1 {
                let x = u as f64 + 0.5;
                // The ray caster's own test, on the pixel centre.
                let colour =
                    if near.iter().any(|r| x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3]) {
                        let scene = self.room.scene;
                        let (colour, id) =
                            self.renderer.shade(scene, self.view, self.all_rects, x, y);
                        if let Some(k) = self.window.index(u, v) {
                            ids[k] = code(id);
                        }
                        colour
                    } else {
                        self.room_pixel(u, v, u0, fy, cell)
                    };
                for ch in 0..3 {
                    rgb[ch][u - u0] = colour[ch] as f32;
                }
            }
            // Developed a cell row at a time, as the lanes do.
            sink.put(v * self.w + u0, u1 - u0, &rgb);
        }
    }

    /// The room's colour at pixel (u, v) of a cell starting at column `u0`, `fy` down it: on
    /// the cell's face with its smooth parts interpolated, or, off a one-face cell, wherever
    /// its ray leaves the room.
    #[inline(always)]
    fn room_pixel(
        &self,
        u: usize,
        v: usize,
        u0: usize,
        fy: f64,
        cell: &Option<Cell>,
    ) -> Vector3<f64> {
        let (room, scene) = (self.room, self.room.scene);
        let d = self.rows[v] + self.along_u * self.xs[u];
        match cell {
            Some(cell) => {
                let p = room.on_face(&d, cell.face);
                let fx = (u - u0) as f64 / CELL as f64;
                scene.room_colour(&p, cell.face, cell.fields(fx, fy))
            }
            None => match room.hit(&d) {
                Some((p, face)) => scene.room_colour(&p, face, scene.room_fields(&p, face)),
                None => Vector3::zeros(),
            },
        }
    }
}

/// The pixels around every object's rectangle (two pixels of margin): the only ones that can
/// show an object or border one, so the only ones whose ids are kept.
struct Window {
    u0: usize,
    v0: usize,
    cols: usize,
    rows: usize,
    /// The image's size: past its border there is no neighbour to differ from.
    w: usize,
    h: usize,
}

impl Window {
    fn around(rects: &[[f64; 4]], w: usize, h: usize) -> Self {
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for r in rects.iter().filter(|r| r[0] <= r[2] && r[1] <= r[3]) {
            b = [b[0].min(r[0]), b[1].min(r[1]), b[2].max(r[2]), b[3].max(r[3])];
        }
        if !(b[0] <= b[2] && b[1] <= b[3]) {
            return Self { u0: 0, v0: 0, cols: 0, rows: 0, w, h };
        }
        let lo = |x: f64, n: usize| ((x.floor() - 2.0).max(0.0) as usize).min(n);
        let hi = |x: f64, n: usize| ((x.ceil() + 2.0).max(0.0) as usize).min(n);
        let (u0, v0) = (lo(b[0], w), lo(b[1], h));
        let (u1, v1) = (hi(b[2], w), hi(b[3], h));
        Self { u0, v0, cols: u1.saturating_sub(u0), rows: v1.saturating_sub(v0), w, h }
    }

    fn len(&self) -> usize {
        self.cols * self.rows
    }

    fn index(&self, u: usize, v: usize) -> Option<usize> {
        let (du, dv) = (u.checked_sub(self.u0)?, v.checked_sub(self.v0)?);
        (du < self.cols && dv < self.rows).then_some(dv * self.cols + du)
    }

    /// Pixels whose object differs from a 4-neighbour's inside the image, as the ray caster
    /// finds them (outside the window every pixel is the room's). Only the columns where this
    /// row or the rows above and below hold an object can differ, so a row is scanned over that
    /// span alone (the window is the hull of every rectangle: in formation, mostly room).
    fn edges(&self, ids: &[Code]) -> Vec<(usize, usize)> {
        let (cols, rows) = (self.cols, self.rows);
        let mut out = Vec::new();
        if cols == 0 || rows == 0 {
            return out;
        }
        // A neighbour outside the window is the room's (0), past the image's border there is
        // none: it reads as the pixel's own id.
        let at_left = self.u0 == 0;
        let at_right = self.u0 + cols == self.w;
        let row = |dv: usize| &ids[dv * cols..][..cols];
        for dv in 0..rows {
            let here = row(dv);
            let above = dv.checked_sub(1).map(row);
            let below = (dv + 1 < rows).then(|| row(dv + 1));
            let span = |r: &[Code]| {
                let first = r.iter().position(|&id| id != 0)?;
                let last = r.iter().rposition(|&id| id != 0)?;
                Some((first, last))
            };
            let Some((first, last)) = [Some(here), above, below]
                .into_iter()
                .flatten()
                .filter_map(span)
                .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
            else {
                continue;
            };
            let v = self.v0 + dv;
            for du in first.saturating_sub(1)..(last + 2).min(cols) {
                let id = here[du];
                let left = match du.checked_sub(1) {
                    Some(k) => here[k],
                    None if at_left => id,
                    None => 0,
                };
                let right = match here.get(du + 1) {
                    Some(&k) => k,
                    None if at_right => id,
                    None => 0,
                };
                let up = match above {
                    Some(a) => a[du],
                    None if v == 0 => id,
                    None => 0,
                };
                let down = match below {
                    Some(b) => b[du],
                    None if v + 1 == self.h => id,
                    None => 0,
                };
                if left != id || right != id || up != id || down != id {
                    out.push((self.u0 + du, v));
                }
            }
        }
        out
    }
}

/// Pixels of each object in the id buffer: index 0 the landmark, 1 + j drone j.
fn count(ids: &[Code], n_drones: usize) -> Vec<u32> {
    let mut counts = vec![0u32; n_drones + 1];
    for id in ids {
        if *id >= 1 && usize::from(*id) <= n_drones + 1 {
            counts[usize::from(*id) - 1] += 1;
        }
    }
    counts
}

/// The room as one camera sees it: where a ray from the camera leaves it.
struct RoomView<'a> {
    scene: &'a Scene<'a>,
    o: Vector3<f64>,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl RoomView<'_> {
    /// Where the ray along `d` meets the plane of `face` (known to be where it leaves).
    #[inline(always)]
    fn on_face(&self, d: &Vector3<f64>, face: u8) -> Vector3<f64> {
        let a = usize::from(face / 2);
        let bound = if face % 2 == 1 { self.hi[a] } else { self.lo[a] };
        self.o + d * ((bound - self.o[a]) / d[a])
    }

    /// The W point and face where the ray along `d` leaves the room.
    fn hit(&self, d: &Vector3<f64>) -> Option<(Vector3<f64>, u8)> {
        self.scene.room_exit(&Ray { o: self.o, d: *d }).map(|h| (h.local, h.face))
    }
}

/// The room texture's smooth parts ([`Scene::room_fields`]) sampled at every cell's corners:
/// value noise varies over tens of pixels, so a cell whose four corners lie on one face —
/// then all of it does, a face's pixels being the convex projection of a rectangle — takes that
/// face's plane for every pixel and interpolates the corners instead of hashing eight lattice
/// points a pixel; the sharp parts (tiles, grout, bands, the panels' edges) stay per pixel.
struct Grid {
    cols: usize,
    faces: Vec<u8>,
    fields: Vec<[f64; 2]>,
    points: Vec<Vector3<f64>>,
}

/// No face: a corner whose ray leaves the room nowhere (never for a camera inside it).
const NO_FACE: u8 = u8::MAX;

impl Grid {
    fn sample(room: &RoomView, view: &View, c: &PinholeCamera, w: usize, h: usize) -> Self {
        let cols = w.div_ceil(CELL) + 1;
        let rows = h.div_ceil(CELL) + 1;
        let mut faces = Vec::with_capacity(cols * rows);
        let mut fields = Vec::with_capacity(cols * rows);
        let mut points = Vec::with_capacity(cols * rows);
        for gy in 0..rows {
            for gx in 0..cols {
                let (x, y) = ((gx * CELL) as f64 + 0.5, (gy * CELL) as f64 + 0.5);
                let d = view.r_wc * Vector3::new((x - c.cx) / c.fx, (y - c.cy) / c.fy, 1.0);
                match room.hit(&d) {
                    Some((p, face)) => {
                        faces.push(face);
                        fields.push(room.scene.room_fields(&p, face));
                        points.push(p);
                    }
                    None => {
                        faces.push(NO_FACE);
                        fields.push([0.0; 2]);
                        points.push(Vector3::zeros());
                    }
                }
            }
        }
        Self { cols, faces, fields, points }
    }

    /// Cell (gx, gy) when its four corners are on one face; `None` (every pixel finds its
    /// own face and computes its fields) otherwise.
    fn cell(&self, gx: usize, gy: usize) -> Option<Cell> {
        let i = gy * self.cols + gx;
        let k = [i, i + 1, i + self.cols, i + self.cols + 1];
        let face = self.faces[i];
        (face != NO_FACE && k.iter().all(|&j| self.faces[j] == face)).then(|| Cell {
            face,
            corners: k.map(|j| self.fields[j]),
            points: k.map(|j| self.points[j]),
        })
    }
}

#[cfg(test)]
mod window_tests {
    use super::*;

    /// The edge rule pixel by pixel over the whole image, as the ray caster applies it.
    fn brute(window: &Window, ids: &[Code]) -> Vec<(usize, usize)> {
        let id_at = |u: usize, v: usize| window.index(u, v).map_or(0, |k| ids[k]);
        let mut out = Vec::new();
        for v in 0..window.h {
            for u in 0..window.w {
                let id = id_at(u, v);
                let differs = |du: isize, dv: isize| {
                    let (x, y) = (u as isize + du, v as isize + dv);
                    x >= 0
                        && y >= 0
                        && (x as usize) < window.w
                        && (y as usize) < window.h
                        && id_at(x as usize, y as usize) != id
                };
                if differs(-1, 0) || differs(1, 0) || differs(0, -1) || differs(0, 1) {
                    out.push((u, v));
                }
            }
        }
        out
    }

    #[test]
    fn edges_by_spans_are_the_pixel_by_pixel_rule() {
        let mut state = 12345u32;
        let mut next = move |n: u32| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state % n
        };
        // Windows inside the image and touching each of its borders, with sparse objects.
        for (rect, w, h) in [
            ([5.0, 4.0, 20.0, 15.0], 32, 24),
            ([0.0, 0.0, 31.0, 23.0], 32, 24),
            ([-3.0, 10.0, 12.0, 30.0], 32, 24),
            ([20.0, -1.0, 40.0, 9.0], 32, 24),
        ] {
            let window = Window::around(&[rect], w, h);
            assert!(window.len() > 0);
            for _ in 0..20 {
                let mut ids = vec![0 as Code; window.len()];
                for _ in 0..next(12) {
                    // Objects keep off the window's border, as its margin keeps them (past it
                    // every pixel is the room's), except where that is the image's.
                    let lo_u = usize::from(window.u0 > 0);
                    let lo_v = usize::from(window.v0 > 0);
                    let hi_u = window.cols - usize::from(window.u0 + window.cols < w);
                    let hi_v = window.rows - usize::from(window.v0 + window.rows < h);
                    let cu = lo_u + next((hi_u - lo_u) as u32) as usize;
                    let cv = lo_v + next((hi_v - lo_v) as u32) as usize;
                    let id = 1 + next(3) as Code;
                    for dv in 0..=next(4) as usize {
                        for du in 0..=next(5) as usize {
                            if let Some(k) = (cv + dv < hi_v && cu + du < hi_u)
                                .then(|| (cv + dv) * window.cols + cu + du)
                            {
                                ids[k] = id;
                            }
                        }
                    }
                }
                assert_eq!(window.edges(&ids), brute(&window, &ids), "window {rect:?}");
            }
        }
    }
}
