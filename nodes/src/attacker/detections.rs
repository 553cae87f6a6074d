//! The attacker's detection-level path: one target's raw detections through its [`Tamper`]
//! models onto `<robot>/detections_attacked`, with the decisions on `attack/<robot>/log` and in
//! `attack-<robot>.csv`, under the lockstep and realtime rules of the module above.

use crate::window::Answer;
use advswarm_attacker::Tamper;
use advswarm_bus::Outlet;
use advswarm_experiment::runlog::{AttackRow, RowWriter};
use advswarm_experiment::stats::DropCounts;
use advswarm_experiment::stats::DropReason;
use advswarm_protocol::{Detections, Header, RobotId, encode};
use zenoh::key_expr::KeyExpr;

/// One target of the attack.
pub(super) struct Target {
    pub robot: RobotId,
    pub tamper: Tamper,
    pub out: Outlet,
    pub out_key: KeyExpr<'static>,
    pub log: Outlet,
    pub rows: RowWriter,
    /// Lockstep: the ticks answered and their output bytes.
    pub answered: crate::window::Answered,
    /// The camera path, when the attack has image models.
    pub camera: Option<super::CameraPath>,
}

/// Tampers with one frame of one target and publishes the result and the log.
pub(super) async fn tamper_one(
    t: &mut Target,
    d: Detections,
    lockstep: bool,
    session: &zenoh::Session,
    me: &RobotId,
    drops: &mut DropCounts,
) -> anyhow::Result<()> {
    let k = d.header.tick;
    if lockstep {
        match t.answered.check(k) {
            Answer::New => {}
            Answer::Again(bytes) => return t.out.send_bytes(bytes.clone()).await,
            Answer::Refuse => {
                drops.count(DropReason::StaleTick, t.out_key.as_str());
                return Ok(());
            }
        }
    }
    let o = t.tamper.apply(k, &d.boxes, d.image_width, d.image_height);
    let boxes_in = d.boxes.len();
    let log = o.to_log(
        Header::new(d.header.swarm.clone(), me.clone(), k, d.header.stamp_ns).in_run(d.header.run),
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
        // One buffer for the answer and its resends.
        let bytes = advswarm_bus::Payload::from(bytes);
        t.out.send_bytes(bytes.clone()).await?;
        t.answered.insert(k, bytes);
    } else if !o.lost {
        if o.delay_s > 0.0 {
            let session = session.clone();
            let key = t.out_key.clone();
            let delay = advswarm_experiment::config::clamped(o.delay_s);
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
