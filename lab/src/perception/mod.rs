//! The renderer's dataset command (`advswarm dataset`, [`dataset`]) and the detector's
//! evaluation on rendered frames ([`evaluate`]).

pub mod dataset;
pub mod evaluate;

#[cfg(test)]
mod tests;
