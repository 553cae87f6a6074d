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
use std::sync::{Arc, mpsc};

/// Renders the robots' cameras: the frames of a tick split between the calling thread and
/// workers that live as long as the cameras. A thread spawned per tick cost about a fifth of
/// the render time (its stack, a cold allocator arena whose pages fault in anew; BENCHMARKS.md).
pub struct SimCameras {
    painter: Arc<Painter>,
    workers: Vec<Worker>,
    seed: u64,
}

/// What turns a shot into a frame: the renderer and the wire encoding.
struct Painter {
    renderer: Renderer,
    encoding: FrameEncoding,
    quality: u8,
}

/// One robot's frame to render: its header, shot and noise seed.
struct Job {
    header: Header,
    view: View,
    others: Vec<DronePose>,
    noise: u64,
}

/// A render thread: jobs in, frames out in the order given.
struct Worker {
    jobs: Option<mpsc::Sender<Vec<Job>>>,
    frames: mpsc::Receiver<Vec<Result<CameraFrame, FrameError>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Worker {
    fn spawn(painter: Arc<Painter>, n: usize) -> std::io::Result<Self> {
        let (jobs, inbox) = mpsc::channel::<Vec<Job>>();
        let (outbox, frames) = mpsc::channel();
        let thread = std::thread::Builder::new().name(format!("render-{n}")).spawn(move || {
            // Ends when the cameras are dropped (the sender goes) or nobody reads any more.
            while let Ok(batch) = inbox.recv() {
                if outbox.send(painter.paint_all(batch)).is_err() {
                    break;
                }
            }
        })?;
        Ok(Self { jobs: Some(jobs), frames, thread: Some(thread) })
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Painter {
    fn paint(&self, job: Job) -> Result<CameraFrame, FrameError> {
        let (w, h) = self.renderer.size();
        let mut rgb = Vec::new();
        let labels = self.renderer.render(&job.view, &job.others, None, job.noise, &mut rgb);
        let image = frames::encode(rgb, w, h, self.encoding, self.quality)?;
        let oracle_boxes =
            labels.iter().map(|l| Detection { class: l.class, conf: 1.0, xywh: l.xywh }).collect();
        Ok(CameraFrame {
            header: job.header,
            width: w,
            height: h,
            image: Some(image),
            oracle_boxes,
        })
    }

    fn paint_all(&self, jobs: Vec<Job>) -> Vec<Result<CameraFrame, FrameError>> {
        jobs.into_iter().map(|j| self.paint(j)).collect()
    }
}

fn pose(world: &World, j: usize) -> Option<(Vector3<f64>, UnitQuaternion<f64>)> {
    let t = world.truth(j)?;
    let [w, x, y, z] = t.attitude;
    Some((Vector3::from(t.position), UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))))
}

/// The sensor noise's seed of robot i's frame of tick k in a run of seed `seed`: one noise
/// stream per (run, robot, tick), so the same frame whenever tick k is rendered.
pub(crate) fn noise_seed(seed: u64, i: usize, tick: u64) -> u64 {
    seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ tick.wrapping_mul(0xD1B5_4A32_D192_ED03)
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
    /// Starts the render threads: up to four in all, the caller's one of them.
    pub fn new(section: &PerceptionSection, world: &World, seed: u64) -> anyhow::Result<Self> {
        let o = &world.config().oracle;
        let renderer = Renderer::new(
            world.camera().clone(),
            section.render.clone(),
            o.landmark_size,
            o.drone_size,
        )
        .map_err(anyhow::Error::from)?;
        let painter = Arc::new(Painter {
            renderer,
            encoding: section.encoding,
            quality: section.jpeg_quality,
        });
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 4);
        let helpers = threads.min(world.len().max(1)) - 1;
        let workers = (0..helpers)
            .map(|n| Worker::spawn(Arc::clone(&painter), n + 1))
            .collect::<std::io::Result<Vec<_>>>()
            .context("start a render thread")?;
        Ok(Self { painter, workers, seed })
    }

    /// Robot i's job of tick k (header given): its shot and its noise seed.
    fn job(&self, world: &World, i: usize, header: Header) -> Result<Job, FrameError> {
        let Some((view, others)) = shot(world, self.painter.renderer.camera(), i) else {
            return Err(FrameError::NoImage);
        };
        let noise = noise_seed(self.seed, i, header.tick);
        Ok(Job { header, view, others, noise })
    }

    /// Every robot's frame of one tick, in robot order, rendered on the caller's thread and
    /// the workers (frames are independent, each a pure function of its job).
    pub fn frames(&self, world: &World, headers: Vec<Header>) -> anyhow::Result<Vec<CameraFrame>> {
        let n = headers.len();
        let jobs = headers
            .into_iter()
            .enumerate()
            .map(|(i, h)| self.job(world, i, h))
            .collect::<Result<Vec<_>, _>>()
            .context("render")?;
        // Contiguous batches, the first for this thread, the rest one a worker.
        let chunk = n.div_ceil(self.workers.len() + 1).max(1);
        let mut batches: Vec<Vec<Job>> = Vec::new();
        let mut jobs = jobs.into_iter().peekable();
        while jobs.peek().is_some() {
            batches.push(jobs.by_ref().take(chunk).collect());
        }
        let mut batches = batches.into_iter();
        let own = batches.next().unwrap_or_default();
        let mut asked = Vec::new();
        for (worker, batch) in self.workers.iter().zip(batches) {
            let sent = worker.jobs.as_ref().is_some_and(|tx| tx.send(batch).is_ok());
            anyhow::ensure!(sent, "a render thread has stopped");
            asked.push(worker);
        }
        let mut results = self.painter.paint_all(own);
        for worker in asked {
            results.extend(worker.frames.recv().context("a render thread has stopped")?);
        }
        anyhow::ensure!(results.len() == n, "a render thread lost frames");
        results.into_iter().map(|r| r.context("render")).collect()
    }
}
