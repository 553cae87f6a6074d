//! Under feature `zenoh`: every key we build is a valid (canonical) Zenoh key expression, and
//! our selectors intersect exactly the keys `Selector::matches` says, by Zenoh's own
//! `intersects`.
#![cfg(feature = "zenoh")]

mod common;

use advswarm_protocol::*;
use common::*;
use proptest::prelude::*;
use zenoh::key_expr::KeyExpr;

fn any_key() -> impl Strategy<Value = Key> {
    (swarm_name(), robot_id(), prop::sample::select(Topic::ALL.to_vec()), any::<u64>()).prop_map(
        |(s, r, t, run)| {
            if t == Topic::Alive {
                Key::alive(s, r, run)
            } else if t.is_per_robot() {
                Key::per_robot(s, r, t).unwrap()
            } else {
                Key::swarm_wide(s, t).unwrap()
            }
        },
    )
}

/// Every key of two swarms and three robots (one of them named like a topic, in other case).
fn universe() -> Vec<Key> {
    let mut keys = Vec::new();
    for s in ["lab", "field"] {
        let s = SwarmName::new(s).unwrap();
        for t in Topic::ALL {
            if t.is_per_robot() {
                for r in ["r1", "r2", "State"] {
                    match t {
                        // Two runs' tokens of each robot.
                        Topic::Alive => {
                            keys.extend([7, 8].map(|run| Key::alive(s.clone(), rid(r), run)))
                        }
                        _ => keys.push(Key::per_robot(s.clone(), rid(r), t).unwrap()),
                    }
                }
            } else {
                keys.push(Key::swarm_wide(s.clone(), t).unwrap());
            }
        }
    }
    keys
}

fn selectors() -> Vec<Selector> {
    let mut sels = vec![Selector::everything()];
    for s in ["lab", "field"] {
        let s = SwarmName::new(s).unwrap();
        sels.push(Selector::swarm(s.clone()));
        sels.push(Selector::robot(s.clone(), rid("r1")));
        sels.push(Selector::key(Key::clock(s.clone())));
        sels.push(Selector::key(Key::attack_log(s.clone(), rid("r2"))));
        sels.push(Selector::key(Key::alive(s.clone(), rid("r2"), 8)));
        sels.push(Selector::alive_in_run(s.clone(), 7));
        sels.push(Selector::alive_of(s.clone(), rid("State")));
        for t in Topic::ALL.into_iter().filter(|t| t.is_per_robot()) {
            sels.push(Selector::every_robot(s.clone(), t).unwrap());
        }
    }
    sels
}

#[test]
fn selectors_intersect_exactly_the_intended_keys() {
    let keys = universe();
    for sel in selectors() {
        let sel_ke = sel.to_key_expr();
        assert_eq!(sel_ke.as_str(), sel.to_string(), "selector not canonical");
        let mut hits = 0;
        for k in &keys {
            let k_ke: KeyExpr<'static> = k.into();
            assert_eq!(sel_ke.intersects(&k_ke), sel.matches(k), "{sel} vs {k}");
            assert_eq!(sel_ke.includes(&k_ke), sel.matches(k), "{sel} includes {k}");
            hits += usize::from(sel.matches(k));
        }
        assert!(hits > 0, "{sel} selects nothing");
    }
}

#[test]
fn every_robot_state_selects_only_states() {
    let sel: KeyExpr<'static> = Selector::every_robot(swarm(), Topic::State).unwrap().into();
    assert_eq!(sel.as_str(), "advswarm/lab/*/state");
    let hits: Vec<String> = universe()
        .iter()
        .filter(|k| sel.intersects(&k.to_key_expr()))
        .map(Key::to_string)
        .collect();
    assert_eq!(
        hits,
        ["advswarm/lab/r1/state", "advswarm/lab/r2/state", "advswarm/lab/State/state"]
    );
}

proptest! {
    #[test]
    fn every_key_is_a_canonical_key_expr(k in any_key()) {
        let s = k.to_string();
        let ke = KeyExpr::try_from(s.clone());
        prop_assert!(ke.is_ok(), "{s}: {:?}", ke.err());
        let ke = ke.unwrap();
        prop_assert_eq!(ke.as_str(), s.as_str());
        // autocanonize leaves it as is, and it parses back.
        let canon: KeyExpr<'static> = KeyExpr::autocanonize(s.clone()).unwrap();
        prop_assert_eq!(canon.as_str(), s.as_str());
        prop_assert_eq!(Key::try_from(&ke), Ok(k.clone()));
        prop_assert!(!ke.is_wild());
    }

    /// Two distinct keys never intersect: no topic can collide with another.
    #[test]
    fn distinct_keys_do_not_intersect(a in any_key(), b in any_key()) {
        let (ka, kb) = (a.to_key_expr(), b.to_key_expr());
        prop_assert_eq!(ka.intersects(&kb), a == b);
    }
}
