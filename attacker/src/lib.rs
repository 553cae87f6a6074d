//! The attacker: attack models and the tamper node (skeleton until the attacker issue).
