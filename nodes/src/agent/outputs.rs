//! The agent's outputs: a tick's [`TickReport`] turned into its `state`, `telemetry` and `cmd`
//! messages and its log row, published in the order the schedules rely on, and said again
//! byte for byte when the simulator repeats a lockstep tick.

use super::drive::Drive;
use advswarm_agent::pipeline::TickReport;
use advswarm_agent::rejection::Rejections;
use advswarm_bus::Outlet;
use advswarm_experiment::runlog::{
    Association, Control, Estimate, Heard, Lie, LinkUse, LogRow, RowWriter, Truth, Uncertainty,
};
use advswarm_protocol::{
    Alarm, Command, Covariance6, Header, RejectCounts, RobotId, State, SwarmName, Telemetry,
    Timings,
};
use std::path::Path;

/// What the runtime adds to a tick's report: where its data came from and how its links were.
#[derive(Debug, Clone)]
pub(super) struct TickContext {
    /// The detections' stamp, ns (the messages' header stamp).
    pub stamp_ns: u64,
    /// Neighbours with a_ij > 0 that were not usable (realtime: slow or gone).
    pub stale: u32,
    /// First tick of the published graph in force (None: the configured σ(t)).
    pub topology_tick: Option<u64>,
    /// The loop was busy with an earlier frame: the report is that tick's, held
    /// ([`super::overload`]).
    pub busy: bool,
    /// The neighbours whose state the tick received, with their ages in ticks.
    pub heard: Vec<Heard>,
    /// Realtime: how far this robot's clock is off (`[[faults]] skew`), ns.
    pub skew_ns: i64,
}

/// One tick's messages and row.
pub(super) struct TickMessages {
    /// `<robot>/state`.
    pub state: State,
    /// `<robot>/cmd`.
    pub command: Command,
    /// `<robot>/telemetry`.
    pub telemetry: Telemetry,
    /// The agent's log row (truth columns empty).
    pub row: LogRow,
}

/// The agent's publishers and log.
pub(super) struct Outputs {
    swarm: SwarmName,
    me: RobotId,
    /// The run's nonce, in every header.
    run: u64,
    /// Realtime: states carry their publish time, so that neighbours can measure latency.
    stamp_on_publish: bool,
    state: Outlet,
    telemetry: Outlet,
    log: RowWriter,
    /// The tick and encoded state of the last tick, resent when the simulator repeats it.
    last_sent: Option<(u64, advswarm_bus::Payload)>,
    /// The state before that: a neighbour stuck one tick behind needs it, not the last one.
    prev_state: Option<advswarm_bus::Payload>,
    /// Ticks published.
    pub ticks_done: u64,
    /// `[attack.compromised]` on this robot: the lie its published state tells.
    pub compromise: Option<advswarm_attacker::Compromise>,
    /// `<robot>/alarm`.
    alarm: Outlet,
    /// The monitors' alarms in force, for the rows from here on (`Watch::labels`).
    pub alarms: Vec<String>,
    /// The neighbours the sight check accuses now, for the states from here on.
    pub accuses: Vec<RobotId>,
}

impl Outputs {
    /// The outputs of robot `me`: `state` on the robots' communication session, `telemetry` on
    /// the main one, rows into `log`.
    pub async fn declare(
        swarm: SwarmName,
        me: RobotId,
        run: u64,
        comm: &zenoh::Session,
        session: &zenoh::Session,
        log: &Path,
        stamp_on_publish: bool,
    ) -> anyhow::Result<Self> {
        use advswarm_protocol::{Key, Topic};
        let key = |topic| Key::per_robot(swarm.clone(), me.clone(), topic).map(|k| k.to_key_expr());
        Ok(Self {
            state: Outlet::declare(comm, key(Topic::State)?).await?,
            telemetry: Outlet::declare(session, key(Topic::Telemetry)?).await?,
            alarm: Outlet::declare(session, key(Topic::Alarm)?).await?,
            alarms: Vec::new(),
            accuses: Vec::new(),
            log: RowWriter::create(log)?,
            swarm,
            me,
            run,
            stamp_on_publish,
            last_sent: None,
            prev_state: None,
            ticks_done: 0,
            compromise: None,
        })
    }

    /// Publishes tick k: state before cmd (the simulator advances on the cmds, and by then every
    /// neighbour must be able to have this tick's state), then the row. `Some(reason)`: the
    /// drive ends the flight.
    pub async fn publish(
        &mut self,
        drive: &mut impl Drive,
        report: &TickReport,
        context: TickContext,
    ) -> anyhow::Result<Option<String>> {
        let skew_ns = context.skew_ns;
        let mut out = self.messages(report, context);
        if let Some(c) = &mut self.compromise {
            // Taken over: the neighbours hear the lie, the robot flies on its estimate.
            let p = &mut out.state.position;
            let claim = c.claim(report.k, report.t, [p[0], p[1]]);
            (out.row.lie.x, out.row.lie.y) = (Some(claim[0] - p[0]), Some(claim[1] - p[1]));
            (p[0], p[1]) = (claim[0], claim[1]);
        }
        if self.stamp_on_publish {
            out.state.header.stamp_ns =
                super::inputs::skewed(advswarm_bus::process::unix_ns(), skew_ns);
        }
        self.state.send(&out.state).await?;
        self.telemetry.send(&out.telemetry).await?;
        let stop = drive.command(&out.command, &out.state).await?;
        self.prev_state = self.last_sent.take().map(|(_, state)| state);
        self.last_sent = Some((report.k, self.state.last()));
        self.log.append(&out.row)?;
        self.ticks_done += 1;
        Ok(stop)
    }

    /// Says the alarms raised or cleared at tick k (stamped `stamp_ns`) on `<robot>/alarm`, and
    /// takes the alarms in force and the accusations for this tick's row and state.
    pub async fn say_alarms(
        &mut self,
        k: u64,
        stamp_ns: u64,
        changes: &[super::watch::Change],
        watch: &super::watch::Watch,
        ids: &[RobotId],
    ) -> anyhow::Result<()> {
        for change in changes {
            let (monitor, about) = super::watch::wire(change.kind);
            let header =
                Header::new(self.swarm.clone(), self.me.clone(), k, stamp_ns).in_run(self.run);
            self.alarm
                .send(&Alarm {
                    header,
                    monitor,
                    about: about.and_then(|j| ids.get(j)).cloned(),
                    raised: change.raised,
                    since_tick: change.since,
                    statistic: change.statistic,
                    threshold: change.threshold,
                })
                .await?;
        }
        self.alarms = watch.labels();
        self.accuses = watch.accused().into_iter().filter_map(|j| ids.get(j).cloned()).collect();
        Ok(())
    }

    /// The simulator repeated tick k (it has not heard our cmd): say it again.
    pub async fn resend(&self, drive: &impl Drive, k: u64) -> anyhow::Result<()> {
        if let Some((tick, state)) = &self.last_sent
            && *tick == k
        {
            if let Some(prev) = &self.prev_state {
                self.state.send_bytes(prev.clone()).await?;
            }
            self.state.send_bytes(state.clone()).await?;
            drive.resend().await?;
        }
        Ok(())
    }

    /// A tick's messages and row.
    pub fn messages(&self, report: &TickReport, context: TickContext) -> TickMessages {
        let step = &report.step;
        let header = Header::new(self.swarm.clone(), self.me.clone(), report.k, context.stamp_ns)
            .in_run(self.run);
        let accepted = report.accepted();
        let rejected = reject_counts(&step.rejections);
        let row = self.row(report, context, accepted, &rejected);
        let (tilt, rc) = (report.tilt, report.rc);
        let t = report.timings;
        TickMessages {
            state: self.state_of(header.clone(), report, accepted),
            command: Command {
                header: header.clone(),
                tilt: [tilt.pitch, tilt.roll],
                vertical_speed: report.vertical_speed,
                yaw_rate: 0.0,
                rc: [rc.roll, rc.pitch, rc.throttle, rc.yaw],
            },
            telemetry: Telemetry {
                header,
                candidates: row.association.candidates,
                accepted: row.association.accepted_box,
                rejected,
                nis: step.nis,
                p_norm2: step.p_norm2,
                positive_definite: step.positive_definite,
                // Localization, gating and filtering are one estimator step (the detector runs
                // upstream, its time is in the agent's stats), so all of it is estimation.
                timings_us: Timings {
                    perception: 0.0,
                    estimation: micros(t.estimation),
                    coordination: micros(t.coordination),
                    total: micros(t.total),
                },
            },
            row,
        }
    }

    /// The tick's `state`: the estimate with its full covariance, and the accusations in force.
    fn state_of(&self, header: Header, report: &TickReport, accepted: bool) -> State {
        let step = &report.step;
        let (x, p) = (step.state.x, step.state.p);
        let mut cov = [0.0; 36];
        for i in 0..6 {
            for j in 0..6 {
                cov[i * 6 + j] = p[(i, j)];
            }
        }
        let v = report.velocity;
        State {
            header,
            position: [x[0], x[1], x[2]],
            velocity: [v.x, v.y, v.z],
            covariance: Covariance6(cov),
            position_measured: accepted,
            obs_ratio: step.obs_ratio,
            localized: report.localized,
            accuses: self.accuses.clone(),
        }
    }

    /// The tick's log row (truth columns and the lie empty), with the alarms in force.
    fn row(
        &self,
        report: &TickReport,
        context: TickContext,
        accepted: bool,
        rejected: &RejectCounts,
    ) -> LogRow {
        let step = &report.step;
        let (x, p) = (step.state.x, step.state.p);
        let v = report.velocity;
        let (tilt, rc) = (report.tilt, report.rc);
        LogRow {
            robot: self.me.as_str().to_owned(),
            tick: report.k,
            t: report.t,
            estimate: Estimate { x: x[0], y: x[1], z: x[2], vx: v.x, vy: v.y, vz: v.z },
            uncertainty: Uncertainty {
                x: p[(0, 0)],
                y: p[(1, 1)],
                z: p[(2, 2)],
                vx: p[(3, 3)],
                vy: p[(4, 4)],
                vz: p[(5, 5)],
                norm2: step.p_norm2,
                positive_definite: step.positive_definite,
                obs_ratio: step.obs_ratio,
            },
            association: Association {
                accepted,
                accepted_box: step.accepted.map(|a| sat(a as u64)),
                candidates: sat(report.candidates as u64),
                rejected: rejected.total(),
                nis: step.nis,
            },
            command: Control {
                tilt_pitch: tilt.pitch,
                tilt_roll: tilt.roll,
                vertical_speed: report.vertical_speed,
                rc_roll: rc.roll,
                rc_pitch: rc.pitch,
                rc_throttle: rc.throttle,
                rc_yaw: rc.yaw,
            },
            links: LinkUse {
                used: sat(report.neighbours_used as u64),
                stale: context.stale,
                trimmed: sat((report.trimmed[0] + report.trimmed[1]) as u64),
                topology_tick: context.topology_tick,
                heard: context.heard,
            },
            iter_us: micros(report.timings.total),
            busy: context.busy,
            lie: Lie::default(),
            alarms: self.alarms.clone(),
            truth: Truth::default(),
        }
    }
}

/// The estimator's rejections of a tick by reason, as the wire counts them.
fn reject_counts(r: &Rejections) -> RejectCounts {
    RejectCounts {
        non_finite: sat(r.non_finite),
        non_positive_size: sat(r.non_positive_size),
        confidence_out_of_range: sat(r.confidence_out_of_range),
        centre_outside_image: sat(r.centre_outside_image),
        unknown_class: sat(r.unknown_class),
        other_class: sat(r.other_class),
        gated_out: sat(r.gated_out),
        over_capacity: sat(r.over_capacity),
    }
}

/// A duration in µs.
fn micros(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn sat(v: u64) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}
