//! grainbox: 2D discrete-element simulation of polydisperse disks in a vertically vibrated box,
//! after J. Lee, "Time dependent behavior of granular material in a vibrating box" (Physica A
//! 238, 1997). CGS units throughout: cm, g, s, dyn.
//!
//! The library in layers, each a folder, each using only those below it (CONTRIBUTING.md):
//!
//! - [`study`]: analysis, figures, sweeps, comparisons, the paper reproduced, dt studies;
//! - [`io`]: run files (the HDF5 writer and readers), published whole under a lock;
//! - [`run`]: the protocol, observers and checkpoints, writing through a `Sink`;
//! - [`scene`]: TOML → a validated [`scene::config::Scene`], with the pre-flight checks;
//! - [`engine`]: the step of a built [`engine::step::Simulation`];
//! - [`model`]: the laws (contact, plates, integrators) and the particle state.
//!
//! Data flow: TOML → [`scene::config::Scene`] → [`run::protocol::build`] →
//! [`engine::step::Simulation`] stepped by [`run::protocol::run`] → [`run::observe`] samples and
//! fields → a [`run::protocol::Sink`] such as [`io::writer::H5Writer`].

#![warn(missing_docs)]

pub mod engine;
pub mod io;
pub mod model;
pub mod run;
pub mod scene;
pub mod study;

/// Program version, stored in every output file.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Git revision of the build, when it was built from a git checkout.
pub const GIT_REV: Option<&str> = option_env!("GRAINBOX_GIT_REV");
