//! The simulator's cameras: each robot's frame rendered from the world's ground truth and
//! wrapped as a [`CameraFrame`] for `<robot>/camera`, with the renderer's nominal boxes as the
//! frame's `oracle_boxes` (what a white-box attacker knows of where the landmark is).

use super::frames::{self, FrameError};
use super::{FrameEncoding, PerceptionSection};
use advswarm_agent::camera::PinholeCamera;
use advswarm_protocol::{CameraFrame, Detection, Header};
use advswarm_sim::World;
use advswarm_sim::render::{DronePose, Renderer, View};
use anyhow::Context;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Renders the robots' cameras.
pub struct SimCameras {
    renderer: Renderer,
    encoding: FrameEncoding,
    quality: u8,
    seed: u64,
    threads: usize,
}

fn pose(world: &World, j: usize) -> Option<(Vector3<f64>, UnitQuaternion<f64>)> {
    let t = world.truth(j)?;
    let [w, x, y, z] = t.attitude;
    Some((Vector3::from(t.position), UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))))
}

/// What robot i's camera (`camera`, for its `R_BC`) sees of the world now: its pose and the
/// other robots' (the renderer draws those; its own drone it does not). `None`: no robot i.
pub fn shot(world: &World, camera: &PinholeCamera, i: usize) -> Option<(View, Vec<DronePose>)> {
    let (position, attitude) = pose(world, i)?;
    let view = View { position, r_wc: camera.r_wc(&attitude) };
    let others: Vec<DronePose> = (0..world.len())
        .filter(|&j| j != i)
        .filter_map(|j| pose(world, j).map(|(position, attitude)| DronePose { position, attitude }))
        .collect();
    Some((view, others))
}

impl SimCameras {
    /// The renderer for the world's camera and oracle sizes; `seed` seeds the sensor noise.
    pub fn new(section: &PerceptionSection, world: &World, seed: u64) -> anyhow::Result<Self> {
        let o = &world.config().oracle;
        let renderer = Renderer::new(
            world.camera().clone(),
            section.render.clone(),
            o.landmark_size,
            o.drone_size,
        )
        .map_err(anyhow::Error::from)?;
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(4);
        Ok(Self {
            renderer,
            encoding: section.encoding,
            quality: section.jpeg_quality,
            seed,
            threads,
        })
    }

    /// Robot i's frame of tick k (header given).
    fn frame(&self, world: &World, i: usize, header: Header) -> Result<CameraFrame, FrameError> {
        let (w, h) = self.renderer.size();
        let Some((view, others)) = shot(world, self.renderer.camera(), i) else {
            return Err(FrameError::NoImage);
        };
        // One noise stream per (run, robot, tick): the same frame whenever tick k is rendered.
        let noise = self.seed
            ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ header.tick.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mut rgb = Vec::new();
        let labels = self.renderer.render(&view, &others, None, noise, &mut rgb);
        let image = frames::encode(rgb, w, h, self.encoding, self.quality)?;
        let oracle_boxes =
            labels.iter().map(|l| Detection { class: l.class, conf: 1.0, xywh: l.xywh }).collect();
        Ok(CameraFrame { header, width: w, height: h, image: Some(image), oracle_boxes })
    }

    /// Every robot's frame of one tick, rendered on up to four threads (frames are independent).
    pub fn frames(&self, world: &World, headers: Vec<Header>) -> anyhow::Result<Vec<CameraFrame>> {
        let n = headers.len();
        let chunk = n.div_ceil(self.threads.max(1)).max(1);
        let indexed: Vec<(usize, Header)> = headers.into_iter().enumerate().collect();
        let results: Vec<Result<CameraFrame, FrameError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = indexed
                .chunks(chunk)
                .map(|part| {
                    scope.spawn(move || {
                        part.iter()
                            .map(|(i, h)| self.frame(world, *i, h.clone()))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles.into_iter().flat_map(|h| h.join().unwrap_or_default()).collect()
        });
        anyhow::ensure!(results.len() == n, "a render thread panicked");
        results.into_iter().map(|r| r.context("render")).collect()
    }
}
