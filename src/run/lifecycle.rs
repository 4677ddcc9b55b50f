//! A run's life between its output and its end: where it starts (fresh, or from its checkpoint
//! with `--resume`), how it stops (the first SIGINT or SIGTERM at the next batch boundary with a
//! checkpoint, a second at once), and where its checkpoints go. The caller owns the output: it
//! takes the lock, creates the writer and hands it in as the [`Sink`]; this module never opens a
//! run file.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use super::checkpoint::{self, CheckpointError};
use super::protocol::{self, Control, Outcome, Progress, RunError, RunState, Sink};
use crate::scene::config::Scene;

/// Exit status of a run stopped by SIGINT or SIGTERM (128 + SIGINT, the shell's convention).
pub const EXIT_INTERRUPTED: i32 = 130;

/// Install the stop policy for this process: the first SIGINT or SIGTERM sets the returned flag
/// (the protocol then stops at its next batch boundary, writing a checkpoint); a second one ends
/// the process at once with [`EXIT_INTERRUPTED`].
pub fn stop_on_signals() -> Arc<AtomicBool> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        // Registered first, so that it sees the flag as the previous signal left it.
        let _ = signal_hook::flag::register_conditional_shutdown(
            sig,
            EXIT_INTERRUPTED,
            Arc::clone(&stop),
        );
        let _ = signal_hook::flag::register(sig, Arc::clone(&stop));
    }
    stop
}

/// Where a run starts.
pub enum Start {
    /// From the insertion.
    Fresh,
    /// From a checkpoint: the state and the wall-clock seconds spent before it.
    Resumed(Box<RunState>, f64),
}

/// Where a run with checkpoint `ckpt` starts: with `resume` and a checkpoint, from it (refused if
/// it was written for another scene or build, truncated or damaged); otherwise fresh. The second
/// value is a line to tell the user (a checkpoint left over, or none to resume from).
pub fn start(
    scene: &Scene,
    ckpt: &Path,
    resume: bool,
) -> Result<(Start, Option<String>), CheckpointError> {
    if resume && ckpt.exists() {
        let (state, wall) = checkpoint::load(scene, ckpt)?;
        return Ok((Start::Resumed(Box::new(state), wall), None));
    }
    let note = if resume {
        Some(format!(
            "no checkpoint {}: starting from the beginning",
            ckpt.display()
        ))
    } else if ckpt.exists() {
        Some(format!(
            "note: {} is left from an interrupted run; starting over (--resume continues it)",
            ckpt.display()
        ))
    } else {
        None
    };
    Ok((Start::Fresh, note))
}

/// Why a run did not finish.
#[derive(Debug)]
pub enum Ended {
    /// The bed could not be built (bad input): nothing was run.
    Build(RunError),
    /// The run stopped: interrupted by a signal (a checkpoint was written) or failed.
    Run(RunError),
}

/// A finished run: the protocol's outcome and the wall-clock seconds of the whole run,
/// including those before a checkpoint it was resumed from.
pub struct Finished {
    /// What the protocol measured.
    pub outcome: Outcome,
    /// Wall-clock seconds, s.
    pub wall_seconds: f64,
}

/// Drive `scene` from `start` to its end into `sink`, checkpointing to `ckpt` at the scene's
/// cadence and when `stop` is set; `profile` times the step's sections.
pub fn drive(
    scene: &Scene,
    start: Start,
    ckpt: &Path,
    sink: &mut dyn Sink,
    progress: &mut dyn Progress,
    stop: &AtomicBool,
    profile: bool,
) -> Result<Finished, Ended> {
    let t0 = Instant::now();
    let (mut state, wall_before) = match start {
        Start::Resumed(state, wall) => (*state, wall),
        Start::Fresh => (
            RunState::fresh(
                protocol::build_with(scene, progress, Some(stop)).map_err(Ended::Build)?,
            ),
            0.0,
        ),
    };
    if profile {
        state.sim.keep_profile();
    }
    let mut save = |st: &RunState| {
        let wall = wall_before + t0.elapsed().as_secs_f64();
        checkpoint::save(ckpt, &checkpoint::encode(scene, st, wall)).map_err(|e| e.to_string())
    };
    let mut control = Control::for_scene(scene, Some(stop), &mut save);
    let outcome =
        protocol::run_from(scene, state, sink, progress, &mut control).map_err(Ended::Run)?;
    Ok(Finished {
        outcome,
        wall_seconds: wall_before + t0.elapsed().as_secs_f64(),
    })
}
