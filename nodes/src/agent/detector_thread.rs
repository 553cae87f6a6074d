//! The agent's detector on a thread of its own: frames in, detections out (the agent's loop
//! awaits each frame's, as it did when the model ran on its own thread), so that the thread
//! that holds a core for an inference can be scheduled apart from the agent's bus work.
//!
//! In lockstep the thread runs at Linux's `SCHED_IDLE`. On a host with fewer cores than busy
//! processes (two robots' detectors, the simulator and their bus threads on two cores) an
//! inference of 1.5–2 ms otherwise holds a core while a bus thread woken there — the one that
//! carries the other robot's frame, or this tick's VIO — waits behind it: the scheduler leaves a
//! task just woken on the core it last ran on, and a core that has only just gone idle does not
//! pull it over, so the other robot's detector started up to 2 ms late, one core idle meanwhile
//! (one in every four CPU-milliseconds of Exp. 1 was idle; BENCHMARKS.md). A core running only
//! idle-policy work counts as free to the scheduler: a woken bus thread runs at once, and the
//! other detector starts on the other core. Nothing in lockstep waits on the wall clock, so an
//! inference that yields to everything else costs no correctness, only (under other load) time.
//! In realtime the thread keeps the normal policy: there a late detection is a missed tick.

use super::detector_stage::DetectorStage;
use advswarm_experiment::stats::DetectorStats;
use advswarm_protocol::{CameraFrame, Detections};
use advswarm_tello::video::Frame;
use anyhow::Context;
use std::sync::mpsc;
use tokio::sync::oneshot;

/// What the thread is asked.
enum Request {
    Detect(CameraFrame, oneshot::Sender<Detections>),
    /// Preflight: whether the model finds `class` in a decoded frame of the drone's video.
    Sees(Frame, u32, mpsc::Sender<bool>),
    Stats(mpsc::Sender<DetectorStats>),
}

/// How the detector's thread is scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Priority {
    /// The normal policy (realtime runs, flights).
    Normal,
    /// `SCHED_IDLE` where Linux has it (lockstep runs; see the module docs).
    Idle,
}

/// A [`DetectorStage`] owned by its thread.
pub(super) struct DetectorThread {
    requests: Option<mpsc::Sender<Request>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl DetectorThread {
    /// Moves `stage` onto a new thread scheduled at `priority`.
    pub fn spawn(mut stage: DetectorStage, priority: Priority) -> anyhow::Result<Self> {
        let (requests, inbox) = mpsc::channel::<Request>();
        let thread = std::thread::Builder::new()
            .name("detector".into())
            .spawn(move || {
                if priority == Priority::Idle {
                    yield_to_everything_else();
                }
                // Ends when the agent drops its end.
                while let Ok(request) = inbox.recv() {
                    match request {
                        Request::Detect(frame, reply) => {
                            let _ = reply.send(stage.detect(&frame));
                        }
                        Request::Sees(frame, class, reply) => {
                            let _ = reply.send(stage.sees(&frame, class));
                        }
                        Request::Stats(reply) => {
                            let _ = reply.send(stage.stats());
                        }
                    }
                }
            })
            .context("start the detector's thread")?;
        Ok(Self { requests: Some(requests), thread: Some(thread) })
    }

    fn ask(&self, request: Request) -> anyhow::Result<()> {
        let sent = self.requests.as_ref().is_some_and(|r| r.send(request).is_ok());
        anyhow::ensure!(sent, "the detector's thread has stopped");
        Ok(())
    }

    /// The detections of one frame (the frame's pixels are shared, not copied).
    pub async fn detect(&self, frame: &CameraFrame) -> anyhow::Result<Detections> {
        let (reply, answer) = oneshot::channel();
        self.ask(Request::Detect(frame.clone(), reply))?;
        answer.await.context("the detector's thread has stopped")
    }

    /// Preflight: whether the model finds `class` in a frame of the drone's video (blocks for
    /// one inference).
    pub fn sees(&self, frame: &Frame, class: u32) -> bool {
        let (reply, answer) = mpsc::channel();
        self.ask(Request::Sees(frame.clone(), class, reply)).is_ok()
            && answer.recv().unwrap_or(false)
    }

    /// The stage's counters.
    pub fn stats(&self) -> DetectorStats {
        let (reply, answer) = mpsc::channel();
        match self.ask(Request::Stats(reply)).map(|()| answer.recv()) {
            Ok(Ok(stats)) => stats,
            _ => DetectorStats::default(),
        }
    }
}

impl Drop for DetectorThread {
    fn drop(&mut self) {
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Puts the calling thread under `SCHED_IDLE` (Linux; elsewhere, and if refused, it keeps the
/// normal policy, with a note in the log). An unprivileged thread cannot go back, hence a
/// thread of its own.
fn yield_to_everything_else() {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: sched_setscheduler reads `param` only; pid 0 is the calling thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
        if rc != 0 {
            tracing::info!(
                "detector: SCHED_IDLE refused ({}); it runs at the normal policy",
                std::io::Error::last_os_error()
            );
        }
    }
    #[cfg(not(target_os = "linux"))]
    tracing::info!("detector: no SCHED_IDLE on this OS; it runs at the normal policy");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::PerceptionSection;
    use advswarm_agent::camera::PinholeCamera;
    use advswarm_protocol::{Header, Image, ImageEncoding, RobotId, SwarmName};
    use advswarm_sim::render::{DronePose, Renderer, View};
    use nalgebra::{UnitQuaternion, Vector3};

    #[cfg(target_os = "linux")]
    #[test]
    fn an_idle_thread_runs_under_sched_idle() {
        let policy = std::thread::spawn(|| {
            yield_to_everything_else();
            // SAFETY: no arguments; pid 0 is the calling thread.
            unsafe { libc::sched_getscheduler(0) }
        })
        .join()
        .expect("thread");
        assert_eq!(policy, libc::SCHED_IDLE);
        // SAFETY: as above; this (test) thread was not touched.
        assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_OTHER);
    }

    /// Exp. 1's view from robot 1, rendered, as the simulator's camera message.
    fn exp1_frame() -> CameraFrame {
        let section = PerceptionSection::default();
        let r =
            Renderer::new(PinholeCamera::reference(), section.render, [0.47, 0.28], [0.175, 0.041])
                .expect("renderer");
        let att = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let view = View { position: Vector3::new(0.45, -3.0, 0.7), r_wc: r.camera().r_wc(&att) };
        let other = [DronePose { position: Vector3::new(-0.75, -3.3, 0.7), attitude: att }];
        let mut rgb = Vec::new();
        r.render(&view, &other, None, 5, &mut rgb);
        let (width, height) = r.size();
        CameraFrame {
            header: Header::new(
                SwarmName::new("test").unwrap(),
                RobotId::new("r1").unwrap(),
                12,
                0,
            ),
            width,
            height,
            image: Some(Image { encoding: ImageEncoding::Rgb8, data: rgb.into() }),
            oracle_boxes: Vec::new(),
        }
    }

    fn stage() -> DetectorStage {
        let mut cfg = PerceptionSection::default().detector;
        cfg.model =
            std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(&cfg.model);
        DetectorStage::load(&cfg).unwrap_or_else(|e| panic!("{e:#}"))
    }

    /// On its thread, at either priority, the detector gives what it gives on the caller's
    /// (the shipped model, one thread: bit-identical), counts the frame, and a frame without
    /// pixels is a counted rejection there too.
    #[test]
    fn the_thread_detects_what_the_stage_detects() {
        let frame = exp1_frame();
        let expected = stage().detect(&frame);
        assert!(!expected.boxes.is_empty(), "the landmark is in the view");
        let rt = tokio::runtime::Runtime::new().expect("runtime");
        for priority in [Priority::Idle, Priority::Normal] {
            let thread = DetectorThread::spawn(stage(), priority).expect("thread");
            let got = rt.block_on(thread.detect(&frame)).expect("detections");
            assert_eq!(got, expected, "{priority:?}");
            let blank = CameraFrame { image: None, ..frame.clone() };
            let none = rt.block_on(thread.detect(&blank)).expect("detections");
            assert!(none.boxes.is_empty());
            let stats = thread.stats();
            assert_eq!(stats.frames, 1, "{priority:?}");
            assert_eq!(stats.rejected.get("no_image"), Some(&1), "{priority:?}");
            assert!(stats.median_detect_us.is_some());
        }
    }
}
