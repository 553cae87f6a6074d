//! What each role may put, subscribe to, declare and watch, derived from the experiment; and
//! those rights as Zenoh's `access_control` section (default deny).
//!
//! The lists follow what each node declares (src/node/): a right missing here is a message the
//! router drops, which the secure-run test (tests/security.rs) catches as a changed log.

use super::Role;
use advswarm_experiment::Experiment;
use advswarm_protocol::{Key, RobotId, Selector, Topic};
use serde_json::{Value, json};

/// One role's rights, as key expressions.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Rights {
    /// Keys it may put (and delete) on.
    pub put: Vec<String>,
    /// Keys it may subscribe to (and so receive puts on).
    pub subscribe: Vec<String>,
    /// Liveliness tokens it may declare.
    pub token: Vec<String>,
    /// Liveliness it may watch (subscribe to and query).
    pub watch: Vec<String>,
}

/// Every key of the swarm (a router's or an observer's reach).
fn everything(exp: &Experiment) -> String {
    Selector::swarm(exp.swarm().clone()).to_string()
}

fn per_robot(exp: &Experiment, robot: &RobotId, topic: Topic) -> anyhow::Result<String> {
    Ok(Key::per_robot(exp.swarm().clone(), robot.clone(), topic)?.to_string())
}

fn every_robot(exp: &Experiment, topic: Topic) -> anyhow::Result<String> {
    Ok(Selector::every_robot(exp.swarm().clone(), topic)?.to_string())
}

/// The clock source's liveliness tokens, of any run.
fn timekeeper(exp: &Experiment) -> anyhow::Result<String> {
    let me = RobotId::new(advswarm_experiment::TIMEKEEPER_NAME).map_err(anyhow::Error::from)?;
    Ok(Selector::alive_of(exp.swarm().clone(), me).to_string())
}

/// The rights of `role` in runs of `exp`.
pub fn rights(exp: &Experiment, role: &Role) -> anyhow::Result<Rights> {
    let swarm = exp.swarm().clone();
    let clock = Key::clock(swarm.clone()).to_string();
    let topology = Key::topology(swarm.clone()).to_string();
    let takeoff = Key::takeoff(swarm.clone()).to_string();
    let alive = every_robot(exp, Topic::Alive)?;
    let tello = exp.tello.is_some();
    let real = exp.tello.as_ref().is_some_and(|t| !t.virtual_drones);
    let mut r = Rights { watch: vec![alive.clone()], ..Rights::default() };
    match role {
        Role::Sim => {
            if !real {
                r.put.extend([clock, topology]);
                r.token.push(timekeeper(exp)?);
            }
            for robot in exp.robot_ids() {
                for topic in [Topic::Camera, Topic::Vio, Topic::Detections, Topic::Truth] {
                    r.put.push(per_robot(exp, robot, topic)?);
                }
            }
            r.subscribe.push(every_robot(exp, Topic::Cmd)?);
        }
        Role::Coordinator => {
            r.put.extend([clock, topology, takeoff]);
            r.token.push(timekeeper(exp)?);
            r.subscribe.push(every_robot(exp, Topic::Preflight)?);
        }
        Role::Agent(me) => {
            let i =
                exp.robot_ids().iter().position(|id| id == me).ok_or_else(|| {
                    anyhow::anyhow!("role {role}: no robot {me} in the experiment")
                })?;
            let mut own = vec![Topic::State, Topic::Telemetry, Topic::Alarm];
            if exp.perception.uses_detector() {
                own.push(Topic::Detections); // its detector's boxes, which the attacker reads
            }
            if tello {
                // Its Tello link publishes what the simulator would; it flies over UDP.
                own.extend([Topic::Vio, Topic::Camera, Topic::Preflight]);
            } else {
                own.push(Topic::Cmd);
            }
            for topic in own {
                r.put.push(per_robot(exp, me, topic)?);
            }
            let mut reads = vec![Topic::Vio, exp.detections_topic(i)];
            if exp.perception.uses_detector() {
                reads.push(exp.camera_topic(i));
            }
            for topic in reads {
                r.subscribe.push(per_robot(exp, me, topic)?);
            }
            r.subscribe.extend([clock, topology]);
            if tello {
                r.subscribe.push(takeoff);
            }
            for other in exp.robot_ids().iter().filter(|id| *id != me) {
                r.subscribe.push(per_robot(exp, other, Topic::State)?);
            }
            // A range law of the medium between robots is evaluated on the true positions;
            // the agent reads them for that alone.
            if exp.link_plan().is_some_and(|p| p.needs_positions()) {
                r.subscribe.push(every_robot(exp, Topic::Truth)?);
            }
            r.token.push(Selector::alive_of(swarm, me.clone()).to_string());
        }
        Role::Attacker => {
            let image = exp.attack.as_ref().is_some_and(|a| a.has_image_models());
            for i in exp.attack_targets() {
                let robot = exp.robot_id(i);
                r.put.push(per_robot(exp, robot, Topic::DetectionsAttacked)?);
                r.put.push(Key::attack_log(swarm.clone(), robot.clone()).to_string());
                r.subscribe.push(per_robot(exp, robot, Topic::Detections)?);
                if image {
                    r.put.push(per_robot(exp, robot, exp.camera_topic(i))?);
                    r.subscribe.push(per_robot(exp, robot, Topic::Camera)?);
                }
            }
            r.subscribe.push(clock);
            let me =
                RobotId::new(advswarm_experiment::ATTACKER_NAME).map_err(anyhow::Error::from)?;
            r.token.push(Selector::alive_of(swarm, me).to_string());
        }
        Role::Observer => r.subscribe.push(everything(exp)),
        // A delaying proxy relays bytes; it never opens a session of its own.
        Role::Proxy(_) => {}
        Role::Router(_) => {
            // Routers forward everything between them (the lab's, other sites').
            let all = everything(exp);
            r = Rights {
                put: vec![all.clone()],
                subscribe: vec![all.clone()],
                token: vec![all.clone()],
                watch: vec![all],
            };
        }
    }
    Ok(r)
}

/// One access-control rule: `messages` on `keys` in `flows`, allowed.
fn rule(id: String, messages: &[&str], flows: &[&str], keys: &[String]) -> Value {
    json!({ "id": id, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": keys })
}

/// Zenoh's `access_control` section for the routers of runs of `exp`: every role's rights,
/// default deny. A role is known by its user name (`usrpwd`) or by its certificate's common name
/// (`tls`): two subjects per role, either of which gets its rights, so one file serves both modes
/// (a link without TLS has no common name, one without a password no user name).
pub fn access_control(exp: &Experiment) -> anyhow::Result<Value> {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for role in Role::all(exp) {
        let name = role.user();
        let r = rights(exp, &role)?;
        let mut ids = Vec::new();
        let mut add = |suffix: &str, messages: &[&str], flows: &[&str], keys: &[String]| {
            if !keys.is_empty() {
                let id = format!("{name}-{suffix}");
                rules.push(rule(id.clone(), messages, flows, keys));
                ids.push(id);
            }
        };
        add("put", &["put", "delete"], &["ingress"], &r.put);
        // A client's publisher sends only once it has heard of a matching subscriber, whose
        // declaration may be a wildcard (`*/cmd`) that no single key of the role includes: every
        // role hears the swarm's subscriber declarations (where others listen, not what they say).
        if !r.put.is_empty() {
            add(
                "put-interest",
                &["declare_subscriber"],
                &["egress"],
                std::slice::from_ref(&everything(exp)),
            );
        }
        add("subscribe", &["declare_subscriber"], &["ingress"], &r.subscribe);
        add("receive", &["put", "delete"], &["egress"], &r.subscribe);
        add("token", &["liveliness_token"], &["ingress"], &r.token);
        add(
            "watch",
            &["declare_liveliness_subscriber", "liveliness_query"],
            &["ingress"],
            &r.watch,
        );
        add("watch-receive", &["liveliness_token", "reply"], &["egress"], &r.watch);
        let (user, cert) = (format!("{name}-user"), format!("{name}-cert"));
        subjects.push(json!({ "id": user, "usernames": [name] }));
        subjects.push(json!({ "id": cert, "cert_common_names": [name] }));
        policies.push(json!({ "id": name, "rules": ids, "subjects": [user, cert] }));
    }
    Ok(json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }))
}
