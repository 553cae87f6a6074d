//! The world's seat's check of a robot's command: the simulator's, and `advswarm play
//! --lockstep`'s in its place (`crate::play`). A command counts only if it is this
//! run's, from a robot of the team, on that robot's own key; anything else is a counted drop.

use advswarm_bus::{self as bus, Inbound, decode_counted};
use advswarm_experiment::stats::DropCounts;
use advswarm_experiment::stats::DropReason;
use advswarm_protocol::{Command, Key, RobotId};

/// Decodes and checks a command heard on `inbound`: of run `run`, from one of `ids`, on its own
/// key. Returns the robot's index in `ids` and the command.
pub fn accept_command(
    inbound: &Inbound<()>,
    run: u64,
    ids: &[RobotId],
    drops: &mut DropCounts,
) -> Option<(usize, Command)> {
    let cmd = decode_counted::<Command>(&inbound.payload.to_bytes(), &inbound.key, drops)?;
    bus::same_run(&cmd.header, run, &inbound.key, drops)?;
    let Some(i) = ids.iter().position(|id| *id == cmd.header.robot) else {
        drops.count(DropReason::UnknownRobot, &inbound.key);
        return None;
    };
    // One robot may not command another.
    if Key::parse(&inbound.key).ok().and_then(|k| k.robot().cloned()).as_ref()
        != Some(&cmd.header.robot)
    {
        drops.count(DropReason::KeyMismatch, &inbound.key);
        return None;
    }
    Some((i, cmd))
}

#[cfg(test)]
mod tests {
    use super::*;
    use advswarm_protocol::{Header, SwarmName, encode};
    use zenoh::sample::SampleKind;

    fn heard(key: &str, robot: &str, run: u64) -> Inbound<()> {
        let header =
            Header::new(SwarmName::new("lab").unwrap(), RobotId::new(robot).unwrap(), 3, 105)
                .in_run(run);
        let cmd = Command {
            header,
            tilt: [0.0; 2],
            vertical_speed: 0.0,
            yaw_rate: 0.0,
            rc: [1, 2, 3, 4],
        };
        let payload = bus::Payload::from(encode(&cmd));
        Inbound { tag: (), key: key.into(), kind: SampleKind::Put, payload }
    }

    #[test]
    fn only_this_runs_command_from_a_robot_of_the_team_on_its_own_key_counts() {
        let ids = [RobotId::new("r1").unwrap(), RobotId::new("r2").unwrap()];
        let mut drops = DropCounts::default();
        let ok = accept_command(&heard("advswarm/lab/r2/cmd", "r2", 7), 7, &ids, &mut drops);
        assert_eq!(ok.map(|(i, c)| (i, c.header.tick, c.rc)), Some((1, 3, [1, 2, 3, 4])));
        assert_eq!(drops.total(), 0);

        let mut want = DropCounts::default();
        // r1 speaking for r2 on its own key, and r2 for r1.
        for (key, robot) in [("advswarm/lab/r1/cmd", "r2"), ("advswarm/lab/r2/cmd", "r1")] {
            assert!(accept_command(&heard(key, robot, 7), 7, &ids, &mut drops).is_none());
            want.count(DropReason::KeyMismatch, key);
        }
        // Another run's, a stranger's, garbage.
        let key = "advswarm/lab/r2/cmd";
        assert!(accept_command(&heard(key, "r2", 8), 7, &ids, &mut drops).is_none());
        want.count(DropReason::OtherRun, key);
        let key = "advswarm/lab/r9/cmd";
        assert!(accept_command(&heard(key, "r9", 7), 7, &ids, &mut drops).is_none());
        want.count(DropReason::UnknownRobot, key);
        let mut garbage = heard("advswarm/lab/r2/cmd", "r2", 7);
        garbage.payload = bus::Payload::from(b"\xa1\x61x\x01".to_vec());
        assert!(accept_command(&garbage, 7, &ids, &mut drops).is_none());
        want.count(DropReason::Undecodable, key);
        assert_eq!(drops, want);
    }
}
