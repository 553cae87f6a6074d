//! The simulator's outputs: one tick's clock, graph, sensor data and truth published (and the
//! truth logged), and the whole tick said again byte for byte when a command is late.

use super::{Sim, Slot, TOPOLOGY_REPEAT};
use advswarm_bus::OutletHandle;
use advswarm_experiment::runlog::TruthRow;
use advswarm_protocol::{CameraFrame, Detections, Topology, Truth, Vio};
use anyhow::Context;
use std::time::Instant;

impl Sim {
    /// Publishes the clock, the topology (at tick 0 and at every switch) and every robot's sensor
    /// data and truth for tick k, and logs the truth.
    pub(super) async fn publish_tick(&mut self, k: u64, t: f64) -> anyhow::Result<()> {
        self.sent.clear();
        let clock = self.clock_msg(k, t, false);
        self.clock.send(&clock).await?;
        self.sent.push((Slot::Clock, self.clock.last()));
        let repeat = !self.is_lockstep()
            && self.topology_sent.is_none_or(|at| at.elapsed() >= TOPOLOGY_REPEAT);
        if k == 0 || self.exp.schedule().switches_at(k) || repeat {
            self.publish_topology(k, t).await?;
        }
        let due = self.fleet.as_ref().map(|f| f.due(self.world.time())).unwrap_or_default();
        // The cameras see the world as it is at the start of the tick, before sensing draws.
        let cameras = self.cameras.is_some();
        let mut frames: Vec<Option<CameraFrame>> = Vec::new();
        if let Some(cams) = &self.cameras {
            let started = Instant::now();
            let headers = (0..self.ids.len()).map(|i| self.header(i, k, t)).collect();
            if self.is_lockstep() {
                // Every frame before the rest of the tick, each published by the thread that
                // painted it: the detectors, a tick's longest stage, start while VIO and truth
                // go out, side by side. In lockstep the order is immaterial: an agent runs tick
                // k once all of its inputs of k are in. In realtime VIO goes first (below).
                let outlets: Vec<OutletHandle> =
                    self.robots.iter().map(|r| r.camera.handle()).collect();
                let sent = cams.publish(&self.world, headers, &outlets)?;
                for (i, (robot, bytes)) in self.robots.iter_mut().zip(sent).enumerate() {
                    robot.camera.keep_last(bytes);
                    self.sent.push((Slot::Camera(i), robot.camera.last()));
                }
            } else {
                frames = cams.frames(&self.world, headers)?.into_iter().map(Some).collect();
            }
            self.render_s += started.elapsed().as_secs_f64();
        }
        for i in 0..self.ids.len() {
            let sensed = self.world.sense(i).context("sense: robot index")?;
            // Virtual Tellos: each agent's driver gets its VIO from its drone's state strings.
            if let Some(fleet) = &mut self.fleet {
                fleet.send_sensed(&self.world, i, &sensed, due);
            }
            let truth = self.world.truth(i).context("truth: robot index")?;
            let header = self.header(i, k, t);
            let detections = Detections {
                header: header.clone(),
                image_width: sensed.image_width,
                image_height: sensed.image_height,
                boxes: sensed.detections,
            };
            // VIO first: in realtime the detections trigger the agent's tick, which then has
            // this tick's VIO already.
            if self.fleet.is_none() {
                let out = &mut self.robots[i];
                let vio = Vio {
                    header: header.clone(),
                    velocity: sensed.velocity,
                    attitude: sensed.attitude,
                    velocity_var: Some(sensed.velocity_var),
                    height: Some(sensed.height),
                };
                out.vio.send(&vio).await?;
                self.sent.push((Slot::Vio(i), out.vio.last()));
            }
            if let Some(frame) = frames.get_mut(i).and_then(Option::take) {
                self.send_frame(i, &frame).await?;
            } else if !cameras {
                let out = &mut self.robots[i];
                out.detections.send(&detections).await?;
                self.sent.push((Slot::Detections(i), out.detections.last()));
            }
            self.robots[i]
                .truth
                .send(&Truth {
                    header,
                    position: truth.position,
                    velocity: truth.velocity,
                    attitude: truth.attitude,
                })
                .await?;
            let row = TruthRow::new(self.ids[i].as_str(), k, t, truth.position, truth.velocity);
            self.truth_log.append(&row)?;
        }
        if let Some(fleet) = &mut self.fleet {
            fleet.sent(self.world.time(), due);
        }
        Ok(())
    }

    /// Publishes robot i's camera frame, kept for a resend.
    async fn send_frame(&mut self, i: usize, frame: &CameraFrame) -> anyhow::Result<()> {
        let out = &mut self.robots[i];
        out.camera.send(frame).await?;
        self.sent.push((Slot::Camera(i), out.camera.last()));
        Ok(())
    }

    /// Publishes the graph of σ(t) in force at tick k; its header carries the graph's first
    /// tick, which the clock's `topology_tick` names.
    pub(super) async fn publish_topology(&mut self, k: u64, t: f64) -> anyhow::Result<()> {
        let Some(segment) = self.exp.schedule().at(k) else { return Ok(()) };
        let header = self.header(0, segment.from_tick, t);
        let msg = Topology::new(header, self.ids.clone(), segment.graph.flat().to_vec())
            .with_context(|| format!("topology at tick {k}"))?;
        self.topology.send(&msg).await?;
        self.sent.push((Slot::Topology, self.topology.last()));
        self.topology_sent = Some(Instant::now());
        Ok(())
    }

    pub(super) async fn resend(&mut self) -> anyhow::Result<()> {
        self.resends += 1;
        for (slot, bytes) in &self.sent {
            let outlet = match *slot {
                Slot::Clock => &self.clock,
                Slot::Topology => &self.topology,
                Slot::Detections(i) => &self.robots[i].detections,
                Slot::Camera(i) => &self.robots[i].camera,
                Slot::Vio(i) => &self.robots[i].vio,
            };
            outlet.send_bytes(bytes.clone()).await?;
        }
        Ok(())
    }
}
