//! The simulator's cameras: each robot's frame rendered from the world's ground truth and
//! wrapped as a [`CameraFrame`] for `<robot>/camera`, with the renderer's nominal boxes as the
//! frame's `oracle_boxes` (what a white-box attacker knows of where the landmark is).

use super::frames::{self, FrameError};
use super::{FrameEncoding, PerceptionSection};
use advswarm_agent::camera::PinholeCamera;
use advswarm_bus::{OutletHandle, Payload};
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

/// One robot's frame to render: its header, shot and noise seed, and where the painting thread
/// publishes it (`None`: handed back).
struct Job {
    header: Header,
    view: View,
    others: Vec<DronePose>,
    noise: u64,
    outlet: Option<OutletHandle>,
}

/// What became of a job's frame.
enum Painted {
    /// Handed back to the caller.
    Frame(CameraFrame),
    /// Published by the thread that painted it: its encoding, kept for resends.
    Sent(Payload),
}

impl Painted {
    fn frame(self) -> anyhow::Result<CameraFrame> {
        let Painted::Frame(frame) = self else { anyhow::bail!("a frame to hand back was sent") };
        Ok(frame)
    }

    fn sent(self) -> anyhow::Result<Payload> {
        let Painted::Sent(bytes) = self else { anyhow::bail!("a frame to send was handed back") };
        Ok(bytes)
    }
}

/// A render thread: jobs in, frames out in the order given.
struct Worker {
    jobs: Option<mpsc::Sender<Vec<Job>>>,
    frames: mpsc::Receiver<Vec<anyhow::Result<Painted>>>,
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
    fn paint(&self, job: &Job) -> Result<CameraFrame, FrameError> {
        let (w, h) = self.renderer.size();
        let mut rgb = Vec::new();
        let labels = self.renderer.render(&job.view, &job.others, None, job.noise, &mut rgb);
        let image = frames::encode(rgb, w, h, self.encoding, self.quality)?;
        let oracle_boxes =
            labels.iter().map(|l| Detection { class: l.class, conf: 1.0, xywh: l.xywh }).collect();
        Ok(CameraFrame {
            header: job.header.clone(),
            width: w,
            height: h,
            image: Some(image),
            oracle_boxes,
        })
    }

    /// Paints a job's frame and hands it back, or publishes it from this thread.
    fn deliver(&self, job: Job) -> anyhow::Result<Painted> {
        let frame = self.paint(&job).context("render")?;
        match &job.outlet {
            None => Ok(Painted::Frame(frame)),
            Some(outlet) => {
                // The pixels and a little CBOR around them (header, boxes).
                let size = frame.image.as_ref().map_or(0, |i| i.data.len()) + 1024;
                outlet.send_blocking(&frame, size).map(Painted::Sent)
            }
        }
    }

    fn paint_all(&self, jobs: Vec<Job>) -> Vec<anyhow::Result<Painted>> {
        jobs.into_iter().map(|j| self.deliver(j)).collect()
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
    fn job(
        &self,
        world: &World,
        i: usize,
        header: Header,
        outlet: Option<OutletHandle>,
    ) -> Result<Job, FrameError> {
        let Some((view, others)) = shot(world, self.painter.renderer.camera(), i) else {
            return Err(FrameError::NoImage);
        };
        let noise = noise_seed(self.seed, i, header.tick);
        Ok(Job { header, view, others, noise, outlet })
    }

    /// Every robot's frame of one tick, in robot order, rendered on the caller's thread and
    /// the workers (frames are independent, each a pure function of its job).
    pub fn frames(&self, world: &World, headers: Vec<Header>) -> anyhow::Result<Vec<CameraFrame>> {
        let outlets = vec![None; headers.len()];
        self.run(world, headers, outlets)?.into_iter().map(Painted::frame).collect()
    }

    /// Every robot's frame of one tick rendered as [`Self::frames`] does, each published on
    /// `outlets[i]` by the thread that painted it as soon as it is painted: the frames leave
    /// side by side, and the first robot's detector need not wait for the last robot's frame
    /// (in lockstep a tick's critical path; BENCHMARKS.md). Their encodings in robot order,
    /// for resends.
    pub fn publish(
        &self,
        world: &World,
        headers: Vec<Header>,
        outlets: &[OutletHandle],
    ) -> anyhow::Result<Vec<Payload>> {
        anyhow::ensure!(outlets.len() == headers.len(), "one outlet a frame");
        let outlets = outlets.iter().cloned().map(Some).collect();
        self.run(world, headers, outlets)?.into_iter().map(Painted::sent).collect()
    }

    fn run(
        &self,
        world: &World,
        headers: Vec<Header>,
        outlets: Vec<Option<OutletHandle>>,
    ) -> anyhow::Result<Vec<Painted>> {
        let n = headers.len();
        let jobs = headers
            .into_iter()
            .zip(outlets)
            .enumerate()
            .map(|(i, (h, o))| self.job(world, i, h, o))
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
        results.into_iter().collect()
    }
}
