//! What is done with runs: analysis against the kinetic theory, the paper's figures, sweeps,
//! comparisons of runs, the paper reproduced in one command, and the time-step studies.

pub mod accuracy;
pub mod analysis;
pub mod compare;
pub mod figures;
pub mod flow_figure;
pub mod movie;
pub mod reproduce;
pub mod sweep;
pub mod timestep;
