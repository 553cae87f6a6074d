//! `advswarm attacker`: the tamper node. Sits between the simulator and each target robot's
//! agent: subscribes to the target's raw `detections`, applies the configured attack models
//! ([`Tamper`]), republishes on `<robot>/detections_attacked` (the key that agent reads) and
//! logs what it did on `attack/<robot>/log` and in `attack-<robot>.csv`.
//!
//! Rules, per input message:
//! - undecodable, another schema, or a header naming another robot than the key: dropped and
//!   counted (the simulator's resend brings the real frame again);
//! - lockstep: exactly one output per input tick. A tick seen again (the simulator resends when
//!   a command is late) gets the same output bytes again, not a new draw, so the run stays
//!   deterministic; an older tick is dropped and counted. A lost message is sent as an empty
//!   frame (lockstep needs one message per tick) and a delay is logged, not waited for;
//! - realtime: a lost message is not sent; a delayed one is sent after its delay.

use super::{NodeArgs, shutdown_signal};
use crate::bus::{self, DropCounts, Inbound, Outlet, decode_counted};
use crate::experiment::{ATTACKED_TOPIC, ClockKind, Experiment};
use crate::runlog::{AttackRow, RowWriter};
use advswarm_attacker::Tamper;
use advswarm_protocol::{Detections, Header, Key, RobotId, encode};
use anyhow::Context;
use std::time::Duration;
use tokio::sync::mpsc;

/// The robot name the attacker's own messages and liveliness token use.
pub const ATTACKER_NAME: &str = "attacker";

struct Target {
    robot: RobotId,
    tamper: Tamper,
    out: Outlet,
    out_key: String,
    log: Outlet,
    rows: RowWriter,
    /// Lockstep: the last tick answered and its output bytes.
    last: Option<(u64, Vec<u8>)>,
}

/// Runs the attacker until the simulator's stop tick or a signal.
pub async fn run(args: &NodeArgs) -> anyhow::Result<()> {
    let exp = Experiment::load(&args.config)?;
    let cfg = exp.attack.clone().context("the experiment has no [attack] section")?;
    let swarm = exp.swarm()?;
    let seed = args.seed(&exp);
    let lockstep = exp.experiment.clock == ClockKind::Lockstep;
    let session = bus::open(&args.session_spec(&exp)).await?;
    let me = RobotId::new(ATTACKER_NAME).map_err(|e| anyhow::anyhow!("{e}"))?;

    let (tx, mut rx) = mpsc::unbounded_channel::<Inbound<usize>>();
    let mut targets = Vec::new();
    let mut subs = Vec::new();
    for (slot, i) in exp.attack_targets().into_iter().enumerate() {
        let robot = exp.robot_id(i)?;
        let tamper = Tamper::new(&cfg, exp.experiment.ticks, seed, i as u64)
            .map_err(|e| anyhow::anyhow!("attack: {e}"))?;
        let raw = bus::key(format!("advswarm/{swarm}/{robot}/detections"))?;
        subs.push(bus::subscribe(&session, raw, slot, tx.clone()).await?);
        let out_key = format!("advswarm/{swarm}/{robot}/{ATTACKED_TOPIC}");
        targets.push(Target {
            out: Outlet::declare(&session, bus::key(out_key.clone())?).await?,
            out_key,
            log: Outlet::declare(
                &session,
                Key::attack_log(swarm.clone(), robot.clone()).to_key_expr(),
            )
            .await?,
            rows: RowWriter::create(&args.out.join(format!("attack-{robot}.csv")))?,
            last: None,
            tamper,
            robot,
        });
    }
    let clock_key = bus::key(format!("advswarm/{swarm}/clock"))?;
    let (ctx, mut clock_rx) = mpsc::unbounded_channel::<Inbound<()>>();
    let _clock = bus::subscribe(&session, clock_key, (), ctx).await?;
    drop(tx);
    let token = session
        .liveliness()
        .declare_token(bus::key(format!("advswarm/{swarm}/{ATTACKER_NAME}/alive"))?)
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;

    let mut drops = DropCounts::default();
    // Decode → tamper → encode → publish, per message, µs (the pass-through cost).
    let mut cost_us: Vec<f64> = Vec::new();
    let mut signal = std::pin::pin!(shutdown_signal());
    let result: anyhow::Result<()> = loop {
        tokio::select! {
            msg = rx.recv() => {
                let Some(Inbound { tag, key, payload }) = msg else { break Ok(()) };
                let started = std::time::Instant::now();
                let Some(d) = decode_counted::<Detections>(&payload, &key, &mut drops) else { continue };
                let target = &mut targets[tag];
                if d.header.robot != target.robot {
                    drops.count("wrong_robot", &key);
                    continue;
                }
                if let Err(e) = tamper_one(target, d, lockstep, &session, &me, &mut drops).await {
                    break Err(e);
                }
                if cost_us.len() < 1_000_000 {
                    cost_us.push(started.elapsed().as_secs_f64() * 1e6);
                }
            }
            msg = clock_rx.recv() => {
                if let Some(m) = msg
                    && let Ok(c) = advswarm_protocol::decode::<advswarm_protocol::Clock>(&m.payload)
                    && c.stop
                {
                    break Ok(());
                }
            }
            _ = &mut signal => break Ok(()),
        }
    };
    drop(token);
    let cost = super::percentiles(&mut cost_us);
    let stats = serde_json::json!({
        "dropped": drops,
        "messages": cost_us.len(),
        "per_message_us": cost.map(|(p50, p99)| serde_json::json!({ "p50": p50, "p99": p99 })),
        "peak_rss_mib": super::peak_rss_mib(),
    });
    let path = args.out.join("attacker.stats.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&stats)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    drop(subs);
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

/// Tampers with one frame of one target and publishes the result and the log.
async fn tamper_one(
    t: &mut Target,
    d: Detections,
    lockstep: bool,
    session: &zenoh::Session,
    me: &RobotId,
    drops: &mut DropCounts,
) -> anyhow::Result<()> {
    let k = d.header.tick;
    if lockstep && let Some((last, bytes)) = &t.last {
        if k == *last {
            return t.out.send_bytes(bytes.clone()).await;
        }
        if k < *last {
            drops.count("stale_tick", &t.out_key);
            return Ok(());
        }
    }
    let o = t.tamper.apply(k, &d.boxes, d.image_width, d.image_height);
    let boxes_in = d.boxes.len();
    let log = o.to_log(
        Header::new(d.header.swarm.clone(), me.clone(), k, d.header.stamp_ns),
        t.robot.clone(),
    );
    let row = AttackRow {
        robot: t.robot.as_str().to_owned(),
        tick: k,
        misclassification_active: o.misclassification_active,
        relabelled: o.relabelled,
        removed: o.removed,
        spurious_added: o.spurious_added,
        boxes_in: u32::try_from(boxes_in).unwrap_or(u32::MAX),
        boxes_out: if o.lost { 0 } else { u32::try_from(o.boxes.len()).unwrap_or(u32::MAX) },
        lost: o.lost,
        delay_s: o.delay_s,
    };
    let out = Detections {
        header: d.header.clone(),
        image_width: d.image_width,
        image_height: d.image_height,
        boxes: if o.lost { Vec::new() } else { o.boxes },
    };
    let bytes = encode(&out);
    if lockstep {
        t.out.send_bytes(bytes.clone()).await?;
        t.last = Some((k, bytes));
    } else if !o.lost {
        if o.delay_s > 0.0 {
            let session = session.clone();
            let key = t.out_key.clone();
            let delay = Duration::from_secs_f64(o.delay_s);
            tokio::spawn(async move {
                tokio::time::sleep(delay).await;
                if let Err(e) = session.put(key, bytes).await {
                    tracing::warn!("delayed publish: {e}");
                }
            });
        } else {
            t.out.send_bytes(bytes).await?;
        }
    }
    t.log.send(&log).await?;
    t.rows.append(&row)
}
