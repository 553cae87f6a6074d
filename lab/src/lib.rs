//! `advswarm-lab`: running experiments and making sense of them — the launcher that starts a
//! run's processes and supervises them ([`run`]), many runs at once ([`batch`], [`reproduce`],
//! [`compare`], [`compare_defences`], parameter grids: [`sweep`]), the network-namespace lab ([`netlab`]), the report
//! ([`report`]), the Riccati prediction ([`predict`]), replaying a trace through the estimator
//! ([`replay`], [`trace`]), the recorder and viewer commands ([`record`], [`view`]), the
//! renderer's dataset and the detector's evaluation ([`perception`]).

#![warn(missing_docs)]

pub mod batch;
pub mod compare;
pub mod compare_defences;
pub mod netlab;
pub mod paper;
pub mod perception;
pub mod predict;
pub mod progress;
pub mod record;
pub mod replay;
pub mod report;
pub mod reproduce;
pub mod run;
pub mod runner;
pub mod sweep;
pub mod trace;
pub mod view;
