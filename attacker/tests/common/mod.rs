// Each test binary that includes these helpers uses only some of them.
#![allow(dead_code)]

use advswarm_attacker::{
    AttackConfig, Detection, MisclassificationConfig, ScheduleConfig, SpuriousConfig,
};

pub const K: u64 = 1000;
pub const W: u32 = 640;
pub const H: u32 = 480;

pub fn target() -> Detection {
    Detection { class: 81, conf: 0.8, xywh: [320.0, 240.0, 50.0, 30.0] }
}

pub fn drone() -> Detection {
    Detection { class: 80, conf: 0.6, xywh: [100.0, 80.0, 20.0, 10.0] }
}

pub fn misclass(n: u64, p: f64, relabel_to: Option<u16>) -> AttackConfig {
    AttackConfig {
        misclassification: Some(MisclassificationConfig {
            n: Some(n),
            p,
            relabel_to,
            window: None,
        }),
        ..AttackConfig::default()
    }
}

pub fn spurious(b: u32, q: f64, schedule: Option<ScheduleConfig>) -> AttackConfig {
    AttackConfig {
        spurious: Some(SpuriousConfig {
            b,
            q,
            noise_scale: Default::default(),
            schedule,
            window: None,
        }),
        ..AttackConfig::default()
    }
}
