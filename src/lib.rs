//! grainbox: 2D discrete-element simulation of polydisperse disks in a vertically vibrated box,
//! after J. Lee, "Time dependent behavior of granular material in a vibrating box" (Physica A
//! 238, 1997). CGS units throughout: cm, g, s, dyn.
//!
//! Data flow: TOML → [`config::Scene`] → [`protocol::build`] → [`simulation::Simulation`] stepped by
//! [`protocol::run`] → [`observe`] samples and fields → a [`protocol::Sink`] such as
//! [`output::H5Writer`]. [`sweep`] runs many scenes (resumable, shardable for job arrays);
//! [`results`] reads finished files back; [`compare`] says whether two runs agree.

pub mod accuracy;
pub mod analysis;
pub mod checkpoint;
pub mod compare;
pub mod config;
pub mod contact;
pub mod figures;
pub mod integrate;
pub mod neighbor;
pub mod observe;
pub mod output;
pub mod protocol;
pub mod publish;
pub mod reproduce;
pub mod results;
pub mod rng;
pub mod runfile;
pub mod simulation;
pub mod state;
pub mod sweep;
pub mod wall;

/// Program version, stored in every output file.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Git revision of the build, when it was built from a git checkout.
pub const GIT_REV: Option<&str> = option_env!("GRAINBOX_GIT_REV");
