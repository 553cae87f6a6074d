//! Properties over arbitrary commands and step lengths: no panic, finite state, the ground and
//! the tilt limit hold, and every emitted box is one a detector could emit.

mod common;

use advswarm_sim::{World, WorldConfig};
use common::spec;
use proptest::prelude::*;

fn rc() -> impl Strategy<Value = [i8; 4]> {
    prop::array::uniform4(any::<i8>())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_flights_stay_physical(
        seed in any::<u64>(),
        steps in prop::collection::vec((1e-4f64..0.1, rc(), rc()), 1..60),
    ) {
        let mut cfg = WorldConfig::default();
        cfg.wind.gust_sigma = 0.2;
        let drones = [spec("a", [-2.0, 0.0, 0.2], 0.0), spec("b", [-2.5, 0.4, 0.6], 0.3)];
        let mut w = World::new(&cfg, &drones, seed).unwrap();
        let limit = 10f64.to_radians();
        for (dt, a, b) in steps {
            w.step(dt, &[a, b]).unwrap();
            for i in 0..2 {
                let s = *w.state(i).unwrap();
                prop_assert!(s.is_finite());
                prop_assert!(s.position.z >= 0.0);
                prop_assert!(s.tilt.pitch.abs() <= limit && s.tilt.roll.abs() <= limit);
                let q = w.truth(i).unwrap().attitude;
                prop_assert!((q.iter().map(|c| c * c).sum::<f64>() - 1.0).abs() < 1e-12);
                prop_assert!(q[0] >= 0.0);
                let sensed = w.sense(i).unwrap();
                for d in &sensed.detections {
                    let [x, y, bw, bh] = d.xywh;
                    prop_assert!((0.0..=640.0).contains(&x) && (0.0..=480.0).contains(&y));
                    prop_assert!(bw > 0.0 && bh > 0.0 && bw.is_finite() && bh.is_finite());
                    prop_assert!((0.0..=1.0).contains(&d.conf));
                    prop_assert!(d.class == 80 || d.class == 81);
                }
            }
        }
    }
}
