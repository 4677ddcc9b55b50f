//! The scene: TOML (a file and `--set` overrides) parsed into a validated [`config::Scene`], with
//! the pre-flight checks (memory, stability, insertion) that refuse a scene before any work.

pub mod config;
pub mod preflight;
pub mod sections;
