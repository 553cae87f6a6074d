//! The camera renderer: RGB frames of what a drone's camera sees — the landmark (a textured
//! body of the jackal-UGV's size with wheels), the other drones, the floor, the walls — under a
//! [`Style`] of lighting, textures, blur and sensor noise.
//!
//! A frame is a pure function of the view, the other drones' poses, the style and a noise seed:
//! no clocks, threads or global state, so lockstep runs stay bit-identical.
//!
//! How: one ray per pixel through the pinhole model of the reference camera (the same
//! [`PinholeCamera`] the oracle and the agent use), the nearest of the room and the objects'
//! oriented boxes, Lambertian shading with the landmark's and drones' shadows on the floor;
//! pixels on an object's silhouette get four rays (edges stay sub-pixel accurate, so box widths
//! — and the depths the agent infers from them — are not quantised to whole pixels); then
//! exposure, box blur, sensor noise and the sRGB curve.
//!
//! Labels ([`Label`]) are the objects' nominal boxes, as the oracle projects them (centre of the
//! object, size f·W/z), with how many pixels of each are visible: the training set's ground
//! truth, and what the localization (eq. rel_localization) inverts.

mod cell;
pub mod dataset;
mod develop;
mod geometry;
mod material;
mod raster;
mod room_lanes;
mod scene;

pub use material::Style;
pub use scene::{DronePose, LANDMARK_LENGTH_M};

use advswarm_agent::camera::PinholeCamera;
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::WorldError;
use crate::check::within;
use advswarm_agent::range::Range;
use geometry::Ray;
use scene::{ObjectId, Scene};

/// How a frame's pixels are computed (the look and the labels are the same either way).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// One ray per pixel through the whole scene (four on silhouettes): the reference.
    Raycast,
    /// The room's pixels by the raster's short path, the objects' by the ray caster's
    /// (`raster.rs`): the ray caster's labels exactly, its look within half a level on average,
    /// the shipped detector's held-out scores unchanged, for a fraction of the work (the
    /// default; BENCHMARKS.md).
    #[default]
    Raster,
}

/// `[perception.render]`: how frames are rendered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// `raycast` or `raster`.
    pub engine: Engine,
    /// The look of the frames (lighting, colours, blur, noise); the default is an evenly lit lab.
    pub style: Style,
    /// Half the room's extent along x and y, m (walls at ±this).
    pub room_half_m: [f64; 2],
    /// Ceiling height above the floor, m.
    pub ceiling_m: f64,
    /// Four rays on objects' silhouettes instead of one (sharp, sub-pixel edges).
    pub antialias: bool,
    /// A label is kept when at least this fraction of its nominal box (inside the image) shows
    /// the object: mostly hidden objects are not labelled.
    pub min_visible: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            engine: Engine::default(),
            style: Style::default(),
            room_half_m: [7.0, 7.0],
            ceiling_m: 3.0,
            antialias: true,
            min_visible: 0.2,
        }
    }
}

impl RenderConfig {
    /// Checks every field, naming the first bad one (`perception.render.…`).
    pub fn validate(&self) -> Result<(), WorldError> {
        let bad = |field: &'static str, reason: String| WorldError::config(field, reason);
        self.style.validate().map_err(|e| bad("perception.render.style", e))?;
        for (i, v) in self.room_half_m.iter().enumerate() {
            let field = format!("perception.render.room_half_m[{i}]");
            within(&field, *v, Range::closed(1.0, 1000.0).unit("m"))?;
        }
        within(
            "perception.render.ceiling_m",
            self.ceiling_m,
            Range::left_open(0.5, 100.0).unit("m"),
        )?;
        within("perception.render.min_visible", self.min_visible, Range::probability())?;
        Ok(())
    }
}

/// Where the camera is: the drone's position (robot minus landmark, W) and `R_WC`.
#[derive(Debug, Clone, Copy)]
pub struct View {
    /// Camera centre in W, m.
    pub position: Vector3<f64>,
    /// Camera→world rotation (`PinholeCamera::r_wc` of the drone's attitude).
    pub r_wc: Rotation3<f64>,
}

/// An object's nominal box in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Label {
    /// Class id (ours: 81 jackal-UGV, 80 drone).
    pub class: u16,
    /// Index of the drone among the poses passed in (`None` for the landmark).
    pub drone: Option<usize>,
    /// Centre x, centre y, width, height in pixels, not clipped to the image.
    pub xywh: [f64; 4],
    /// Depth of the object's centre along the optical axis, m.
    pub depth: f64,
    /// Pixels of the frame showing this object.
    pub visible_px: u32,
    /// `visible_px` over the area of the nominal box inside the image.
    pub visible_fraction: f64,
}

impl Label {
    /// The box clipped to a `width`×`height` image as (x0, y0, x1, y1), pixels.
    pub fn clipped_xyxy(&self, width: f64, height: f64) -> [f64; 4] {
        let [x, y, w, h] = self.xywh;
        [
            (x - w / 2.0).clamp(0.0, width),
            (y - h / 2.0).clamp(0.0, height),
            (x + w / 2.0).clamp(0.0, width),
            (y + h / 2.0).clamp(0.0, height),
        ]
    }
}

/// What one frame is rendered of, besides the scene: the view, the look and the noise's seed.
#[derive(Clone, Copy)]
struct Frame<'a> {
    view: &'a View,
    style: &'a Style,
    noise_seed: u64,
}

/// Renders frames for one camera model.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: PinholeCamera,
    cfg: RenderConfig,
    landmark_size: [f64; 2],
    drone_size: [f64; 2],
    /// Linear [0, 1] quantised to 4096 steps → sRGB byte.
    srgb: Box<[u8; develop::CURVE_STEPS]>,
}

/// The classes the renderer labels (the reference's ids).
pub const LANDMARK_CLASS: u16 = 81;
/// Class of the drones' labels.
pub const DRONE_CLASS: u16 = 80;

impl Renderer {
    /// A renderer for `camera` with objects of the oracle's sizes ([w, h], m).
    pub fn new(
        camera: PinholeCamera,
        cfg: RenderConfig,
        landmark_size: [f64; 2],
        drone_size: [f64; 2],
    ) -> Result<Self, WorldError> {
        cfg.validate()?;
        if !landmark_size.iter().chain(&drone_size).all(|v| v.is_finite() && *v > 0.0) {
            return Err(WorldError::config("perception.render", "object sizes must be positive"));
        }
        let srgb = develop::srgb_table();
        Ok(Self { camera, cfg, landmark_size, drone_size, srgb })
    }

    /// The camera model.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// The configuration.
    pub fn config(&self) -> &RenderConfig {
        &self.cfg
    }

    /// Image size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.camera.width as u32, self.camera.height as u32)
    }

    /// Renders one RGB8 frame (row-major, no padding) into `out` and returns the labels of the
    /// objects seen. `drones` are the other drones (the camera's own is not drawn); `style`
    /// overrides the configured one (training images vary it); `noise_seed` seeds the sensor
    /// noise (the simulator derives it from the run seed, the robot and the tick).
    pub fn render(
        &self,
        view: &View,
        drones: &[DronePose],
        style: Option<&Style>,
        noise_seed: u64,
        out: &mut Vec<u8>,
    ) -> Vec<Label> {
        let style = style.unwrap_or(&self.cfg.style);
        let scene = Scene::new(&self.cfg, style, self.landmark_size, self.drone_size, drones);
        let frame = Frame { view, style, noise_seed };
        match self.cfg.engine {
            Engine::Raycast => self.render_raycast(&scene, &frame, out),
            Engine::Raster => self.render_raster(&scene, &frame, out),
        }
    }

    /// [`Renderer::render`] by the ray caster.
    fn render_raycast(&self, scene: &Scene, frame: &Frame, out: &mut Vec<u8>) -> Vec<Label> {
        let Frame { view, style, noise_seed } = *frame;
        let (w, h) = self.size();
        let (w, h) = (w as usize, h as usize);
        let rects = scene.screen_rects(&self.camera, view);
        let mut linear = vec![Vector3::zeros(); w * h];
        let mut ids = vec![ObjectId::Room; w * h];
        for v in 0..h {
            for u in 0..w {
                let (c, id) = self.shade(scene, view, &rects, u as f64 + 0.5, v as f64 + 0.5);
                linear[v * w + u] = c;
                ids[v * w + u] = id;
            }
        }
        if self.cfg.antialias {
            self.smooth_silhouettes(scene, view, &rects, &ids, &mut linear, w, h);
        }
        let labels = self.labels(scene, view, &ids, scene.drones().len());
        self.develop(style, &mut linear, w, h, noise_seed, out);
        labels
    }

    /// Colour and object of the ray through pixel coordinates (x, y).
    fn shade(
        &self,
        scene: &Scene,
        view: &View,
        rects: &[Option<[f64; 4]>],
        x: f64,
        y: f64,
    ) -> (Vector3<f64>, ObjectId) {
        let c = &self.camera;
        let d_c = Vector3::new((x - c.cx) / c.fx, (y - c.cy) / c.fy, 1.0);
        let ray = Ray { o: view.position, d: view.r_wc * d_c };
        let (hit, id) = scene.trace(&ray, |i| {
            rects[i].is_none_or(|r| x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3])
        });
        match hit {
            Some(hit) => (scene.lit(&hit, id), id),
            None => (Vector3::zeros(), ObjectId::Room),
        }
    }

    /// Re-shades every pixel whose object differs from a 4-neighbour's with four rays.
    #[allow(clippy::too_many_arguments)]
    fn smooth_silhouettes(
        &self,
        scene: &Scene,
        view: &View,
        rects: &[Option<[f64; 4]>],
        ids: &[ObjectId],
        linear: &mut [Vector3<f64>],
        w: usize,
        h: usize,
    ) {
        for v in 0..h {
            for u in 0..w {
                let id = ids[v * w + u];
                let edge = (u > 0 && ids[v * w + u - 1] != id)
                    || (u + 1 < w && ids[v * w + u + 1] != id)
                    || (v > 0 && ids[(v - 1) * w + u] != id)
                    || (v + 1 < h && ids[(v + 1) * w + u] != id);
                if edge {
                    linear[v * w + u] = self.silhouette(scene, view, rects, u, v);
                }
            }
        }
    }

    /// A silhouette pixel's colour: the mean of four rays on a rotated grid.
    fn silhouette(
        &self,
        scene: &Scene,
        view: &View,
        rects: &[Option<[f64; 4]>],
        u: usize,
        v: usize,
    ) -> Vector3<f64> {
        const OFFSETS: [(f64, f64); 4] =
            [(0.375, 0.125), (0.875, 0.375), (0.125, 0.625), (0.625, 0.875)];
        let mut sum = Vector3::zeros();
        for (dx, dy) in OFFSETS {
            sum += self.shade(scene, view, rects, u as f64 + dx, v as f64 + dy).0;
        }
        sum / 4.0
    }

    /// Nominal boxes of the landmark and the drones in front of the camera, with visibility.
    fn labels(&self, scene: &Scene, view: &View, ids: &[ObjectId], n_drones: usize) -> Vec<Label> {
        let mut counts = vec![0u32; n_drones + 1];
        for id in ids {
            match id {
                ObjectId::Landmark => counts[0] += 1,
                ObjectId::Drone(j) if *j < n_drones => counts[j + 1] += 1,
                _ => {}
            }
        }
        self.labels_from_counts(scene, view, &counts)
    }

    /// Labels from each object's visible pixels (index 0 the landmark, 1 + j drone j).
    fn labels_from_counts(&self, scene: &Scene, view: &View, counts: &[u32]) -> Vec<Label> {
        let r_cw = view.r_wc.inverse();
        let c = &self.camera;
        let mut out = Vec::new();
        let mut push = |centre: Vector3<f64>,
                        size: [f64; 2],
                        class: u16,
                        drone: Option<usize>,
                        px: u32| {
            let p_c = r_cw * (centre - view.position);
            if p_c.z <= 0.05 {
                return;
            }
            let xywh = [
                c.cx + c.fx * p_c.x / p_c.z,
                c.cy + c.fy * p_c.y / p_c.z,
                c.fx * size[0] / p_c.z,
                c.fy * size[1] / p_c.z,
            ];
            let mut label =
                Label { class, drone, xywh, depth: p_c.z, visible_px: px, visible_fraction: 0.0 };
            let [x0, y0, x1, y1] = label.clipped_xyxy(c.width, c.height);
            let area = (x1 - x0) * (y1 - y0);
            if area <= 0.0 || px == 0 {
                return;
            }
            label.visible_fraction = f64::from(px) / area;
            if label.visible_fraction >= self.cfg.min_visible {
                out.push(label);
            }
        };
        push(scene.landmark_centre(), self.landmark_size, LANDMARK_CLASS, None, counts[0]);
        for (j, d) in scene.drones().iter().enumerate() {
            push(d.position, self.drone_size, DRONE_CLASS, Some(j), counts[j + 1]);
        }
        out
    }

    /// Blur (if the style asks), then development by [`develop::Developer`], into `out`.
    fn develop(
        &self,
        style: &Style,
        linear: &mut [Vector3<f64>],
        w: usize,
        h: usize,
        seed: u64,
        out: &mut Vec<u8>,
    ) {
        if style.blur_px > 0 {
            box_blur(linear, w, h, style.blur_px as usize);
        }
        let linear: Vec<[f32; 3]> =
            linear.iter().map(|px| [px.x as f32, px.y as f32, px.z as f32]).collect();
        out.clear();
        out.resize(w * h * 3, 0);
        develop::Developer::new(&self.srgb, style, seed).frame(&linear, out);
    }
}

/// A pixel of linear storage the blur can average: f64 (the ray caster) or f32 (the raster).
trait Linear: Copy {
    fn zero() -> Self;
    fn add(self, other: Self) -> Self;
    fn div(self, n: f64) -> Self;
}

impl Linear for Vector3<f64> {
    fn zero() -> Self {
        Vector3::zeros()
    }
    fn add(self, other: Self) -> Self {
        self + other
    }
    fn div(self, n: f64) -> Self {
        self / n
    }
}

impl Linear for [f32; 3] {
    fn zero() -> Self {
        [0.0; 3]
    }
    fn add(self, o: Self) -> Self {
        [self[0] + o[0], self[1] + o[1], self[2] + o[2]]
    }
    fn div(self, n: f64) -> Self {
        let n = n as f32;
        [self[0] / n, self[1] / n, self[2] / n]
    }
}

/// Separable box blur of radius r (window 2r + 1), edges clamped.
fn box_blur<P: Linear>(img: &mut [P], w: usize, h: usize, r: usize) {
    let mut tmp = vec![P::zero(); img.len()];
    let n = (2 * r + 1) as f64;
    for v in 0..h {
        for u in 0..w {
            let mut s = P::zero();
            for k in 0..=2 * r {
                let x = (u + k).saturating_sub(r).min(w - 1);
                s = s.add(img[v * w + x]);
            }
            tmp[v * w + u] = s.div(n);
        }
    }
    for v in 0..h {
        for u in 0..w {
            let mut s = P::zero();
            for k in 0..=2 * r {
                let y = (v + k).saturating_sub(r).min(h - 1);
                s = s.add(tmp[y * w + u]);
            }
            img[v * w + u] = s.div(n);
        }
    }
}

#[cfg(test)]
mod tests;
