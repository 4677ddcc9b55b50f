//! The scene: TOML (a file and `--set` overrides) parsed into a validated [`config::Scene`], with
//! the pre-flight checks (memory, stability, insertion) that refuse a scene before any work, and
//! the CSV particle states a scene starts from and a run ends with.

pub mod config;
pub mod initial;
pub mod preflight;
pub mod sections;
