//! The step: the [`step::Simulation`] that advances a built bed by one or many steps — neighbour
//! search, the pair and plate loops, the health check, the energy ledger, the threads. It knows
//! no configuration text, no protocol and no files: it is handed a built simulation and steps it.
//!
//! One concept a file: [`step`] the state and the stepping loops, [`access`] what the layers
//! above may read and set of it (the state is private to the engine), [`neighbor`] the neighbour
//! search, [`health`] the health check, [`energy`] the energy and the ledger, [`profile`] the
//! step's timers; within the engine, `frame` the pair view and contact frame, `plan` the
//! touching-first visiting order, `rows` the row loop, `blocks` the block loop, `lanes` the
//! four-lane touching visits, `plates` the plate rows, `pool` the busy thread pool and `simd`
//! the run-time choice of the AVX2 copies.

pub mod access;
mod blocks;
pub mod energy;
mod frame;
pub mod health;
mod lanes;
pub mod neighbor;
mod plan;
mod plates;
mod pool;
pub mod profile;
mod rows;
mod simd;
pub mod step;
#[cfg(test)]
mod test_bed;
