//! Shared test helpers: fixed sample messages and proptest strategies for every message type.
// Each test binary that includes these helpers uses only some of them.
#![allow(dead_code)]

use advswarm_protocol::*;
use proptest::prelude::*;
use std::f64::consts::FRAC_1_SQRT_2;

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Bytes from hex (whitespace ignored).
pub fn unhex(s: &str) -> Vec<u8> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

pub fn swarm() -> SwarmName {
    SwarmName::new("lab").unwrap()
}

pub fn rid(s: &str) -> RobotId {
    RobotId::new(s).unwrap()
}

pub fn header(robot: &str) -> Header {
    Header::new(swarm(), rid(robot), 42, 840_000_000)
}

// ---------------------------------------------------------------- fixed samples

pub fn sample_camera() -> CameraFrame {
    CameraFrame {
        header: header("r1"),
        width: 640,
        height: 480,
        image: Some(Image {
            encoding: ImageEncoding::Jpeg,
            data: vec![0xff, 0xd8, 0xff, 0xd9].into(),
        }),
        oracle_boxes: vec![Detection { class: 81, conf: 0.875, xywh: [320.5, 240.25, 48.0, 30.0] }],
    }
}

pub fn sample_detections() -> Detections {
    Detections {
        header: header("r2"),
        image_width: 640,
        image_height: 480,
        boxes: vec![
            Detection { class: 81, conf: 0.9, xywh: [312.9, 238.2, 51.5, 30.1] },
            Detection { class: 4, conf: 0.15, xywh: [10.0, 20.0, 1.0, 2.0] },
        ],
    }
}

pub fn sample_vio() -> Vio {
    Vio {
        header: header("r1"),
        velocity: [0.1, -0.2, 0.0],
        attitude: [1.0, 0.0, 0.0, 0.0],
        velocity_var: Some([0.078, 0.078, 0.078]),
        height: None,
    }
}

pub fn sample_state() -> State {
    State {
        header: header("r2"),
        position: [-0.9, 0.05, 0.7],
        velocity: [0.0, 0.6283, 0.0],
        covariance: Covariance6::diagonal([1.0, 1.0, 1.0, 0.05, 0.05, 0.05]),
        position_measured: true,
        obs_ratio: 0.75,
        localized: None,
        accuses: Vec::new(),
    }
}

pub fn sample_command() -> Command {
    Command {
        header: header("r1"),
        tilt: [0.05, -0.025],
        vertical_speed: 0.1,
        yaw_rate: 0.0,
        rc: [-12, 30, 0, -100],
    }
}

pub fn sample_truth() -> Truth {
    Truth {
        header: header("r1"),
        position: [1.0, 2.0, 0.7],
        velocity: [0.0, 0.5, 0.0],
        attitude: [FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2],
    }
}

pub fn sample_telemetry() -> Telemetry {
    Telemetry {
        header: header("r2"),
        candidates: 11,
        accepted: Some(3),
        rejected: RejectCounts {
            non_finite: 1,
            non_positive_size: 2,
            confidence_out_of_range: 0,
            centre_outside_image: 1,
            unknown_class: 0,
            other_class: 1,
            gated_out: 5,
            over_capacity: 0,
        },
        nis: Some(2.5),
        p_norm2: 0.125,
        positive_definite: true,
        timings_us: Timings { perception: 12.5, estimation: 3.25, coordination: 1.0, total: 20.0 },
    }
}

pub fn sample_clock() -> Clock {
    Clock {
        header: header("sim"),
        tick: 42,
        t_s: 0.84,
        dt_s: 0.02,
        mode: ClockMode::Lockstep,
        stop: false,
        topology_tick: None,
    }
}

pub fn sample_topology() -> Topology {
    Topology::new(header("sim"), vec![rid("r1"), rid("r2")], vec![0.0, 1.0, 1.0, 0.0]).unwrap()
}

pub fn sample_attack() -> AttackLog {
    AttackLog {
        header: header("attacker"),
        target: rid("r2"),
        misclassification_active: true,
        relabelled: 1,
        dropped: 0,
        spurious_added: 10,
        delay_s: 0.0,
        bias_xywh: Some([1.5, -2.0, 0.0, 0.0]),
    }
}

pub fn sample_alarm() -> Alarm {
    Alarm {
        header: header("r1"),
        monitor: AlarmMonitor::Sight,
        about: Some(rid("r2")),
        raised: true,
        since_tick: 42,
        statistic: 9.75,
        threshold: 9.2103,
    }
}

// ---------------------------------------------------------------- strategies

/// Finite floats (no NaN, so that `==` is meaningful), including zeros, subnormals and extremes.
pub fn ff() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1e6f64..1e6,
        1 => prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
    ]
}

pub fn f3() -> impl Strategy<Value = [f64; 3]> {
    [ff(), ff(), ff()]
}

pub fn f4() -> impl Strategy<Value = [f64; 4]> {
    [ff(), ff(), ff(), ff()]
}

/// Valid names: 1..=32 chars of [A-Za-z0-9_-], not reserved.
pub fn name() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_-]{1,32}".prop_filter("reserved", |s| !RESERVED_WORDS.contains(&s.as_str()))
}

pub fn robot_id() -> impl Strategy<Value = RobotId> {
    name().prop_map(|s| RobotId::new(s).unwrap())
}

pub fn swarm_name() -> impl Strategy<Value = SwarmName> {
    "[A-Za-z0-9_-]{1,32}".prop_map(|s| SwarmName::new(s).unwrap())
}

pub fn any_header() -> impl Strategy<Value = Header> {
    (swarm_name(), robot_id(), any::<u64>(), any::<u64>())
        .prop_map(|(s, r, tick, stamp)| Header::new(s, r, tick, stamp))
}

pub fn detection() -> impl Strategy<Value = Detection> {
    (any::<u16>(), ff(), f4()).prop_map(|(class, conf, xywh)| Detection { class, conf, xywh })
}

pub fn camera() -> impl Strategy<Value = CameraFrame> {
    let image = prop::option::of(
        (
            prop_oneof![Just(ImageEncoding::Rgb8), Just(ImageEncoding::Jpeg)],
            prop::collection::vec(any::<u8>(), 0..300),
        )
            .prop_map(|(encoding, data)| Image { encoding, data: data.into() }),
    );
    (any_header(), any::<u32>(), any::<u32>(), image, prop::collection::vec(detection(), 0..5))
        .prop_map(|(header, width, height, image, oracle_boxes)| CameraFrame {
            header,
            width,
            height,
            image,
            oracle_boxes,
        })
}

pub fn detections() -> impl Strategy<Value = Detections> {
    (any_header(), any::<u32>(), any::<u32>(), prop::collection::vec(detection(), 0..8)).prop_map(
        |(header, image_width, image_height, boxes)| Detections {
            header,
            image_width,
            image_height,
            boxes,
        },
    )
}

pub fn vio() -> impl Strategy<Value = Vio> {
    (any_header(), f3(), f4(), prop::option::of(f3()), prop::option::of(ff())).prop_map(
        |(header, velocity, attitude, velocity_var, height)| Vio {
            header,
            velocity,
            attitude,
            velocity_var,
            height,
        },
    )
}

pub fn state() -> impl Strategy<Value = State> {
    (
        any_header(),
        f3(),
        f3(),
        prop::collection::vec(ff(), 36),
        any::<bool>(),
        ff(),
        prop::collection::vec(robot_id(), 0..3),
    )
        .prop_map(
            |(header, position, velocity, cov, position_measured, obs_ratio, accuses)| State {
                localized: None,
                accuses,
                header,
                position,
                velocity,
                covariance: Covariance6(cov.try_into().unwrap()),
                position_measured,
                obs_ratio,
            },
        )
}

pub fn command() -> impl Strategy<Value = Command> {
    (any_header(), [ff(), ff()], ff(), ff(), any::<[i8; 4]>()).prop_map(
        |(header, tilt, vertical_speed, yaw_rate, rc)| Command {
            header,
            tilt,
            vertical_speed,
            yaw_rate,
            rc,
        },
    )
}

pub fn truth() -> impl Strategy<Value = Truth> {
    (any_header(), f3(), f3(), f4()).prop_map(|(header, position, velocity, attitude)| Truth {
        header,
        position,
        velocity,
        attitude,
    })
}

pub fn telemetry() -> impl Strategy<Value = Telemetry> {
    let rejected = any::<[u32; 8]>().prop_map(|c| RejectCounts {
        non_finite: c[0],
        non_positive_size: c[1],
        confidence_out_of_range: c[2],
        centre_outside_image: c[3],
        unknown_class: c[4],
        other_class: c[5],
        gated_out: c[6],
        over_capacity: c[7],
    });
    let timings = f4().prop_map(|t| Timings {
        perception: t[0],
        estimation: t[1],
        coordination: t[2],
        total: t[3],
    });
    (
        any_header(),
        any::<u32>(),
        any::<Option<u32>>(),
        rejected,
        prop::option::of(ff()),
        ff(),
        any::<bool>(),
        timings,
    )
        .prop_map(
            |(
                header,
                candidates,
                accepted,
                rejected,
                nis,
                p_norm2,
                positive_definite,
                timings_us,
            )| {
                Telemetry {
                    header,
                    candidates,
                    accepted,
                    rejected,
                    nis,
                    p_norm2,
                    positive_definite,
                    timings_us,
                }
            },
        )
}

pub fn clock() -> impl Strategy<Value = Clock> {
    (
        any_header(),
        any::<u64>(),
        ff(),
        ff(),
        prop_oneof![Just(ClockMode::Lockstep), Just(ClockMode::Realtime)],
        any::<bool>(),
        proptest::option::of(any::<u64>()),
    )
        .prop_map(|(header, tick, t_s, dt_s, mode, stop, topology_tick)| Clock {
            header,
            tick,
            t_s,
            dt_s,
            mode,
            stop,
            topology_tick,
        })
}

pub fn topology() -> impl Strategy<Value = Topology> {
    (any_header(), prop::collection::btree_set(robot_id(), 0..6))
        .prop_flat_map(|(header, robots)| {
            let robots: Vec<RobotId> = robots.into_iter().collect();
            let n = robots.len();
            (Just(header), Just(robots), prop::collection::vec(ff(), n * n))
        })
        .prop_map(|(header, robots, adjacency)| Topology::new(header, robots, adjacency).unwrap())
}

pub fn attack() -> impl Strategy<Value = AttackLog> {
    (any_header(), robot_id(), any::<bool>(), any::<[u32; 3]>(), ff(), prop::option::of(f4()))
        .prop_map(|(header, target, misclassification_active, c, delay_s, bias_xywh)| AttackLog {
            header,
            target,
            misclassification_active,
            relabelled: c[0],
            dropped: c[1],
            spurious_added: c[2],
            delay_s,
            bias_xywh,
        })
}

pub fn alarm() -> impl Strategy<Value = Alarm> {
    let monitor = prop_oneof![
        Just(AlarmMonitor::Nis),
        Just(AlarmMonitor::Misses),
        Just(AlarmMonitor::Gated),
        Just(AlarmMonitor::Observability),
        Just(AlarmMonitor::Sight),
        Just(AlarmMonitor::SightWindow),
        Just(AlarmMonitor::Residual),
    ];
    (any_header(), monitor, prop::option::of(robot_id()), any::<bool>(), any::<u64>(), ff(), ff())
        .prop_map(|(header, monitor, about, raised, since_tick, statistic, threshold)| Alarm {
            header,
            monitor,
            about,
            raised,
            since_tick,
            statistic,
            threshold,
        })
}
