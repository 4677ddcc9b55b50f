//! The step: the [`step::Simulation`] that advances a built bed by one or many steps — neighbour
//! search, the pair and plate loops, the health check, the energy ledger, the threads. It knows
//! no configuration text, no protocol and no files: it is handed a built simulation and steps it.

pub mod neighbor;
pub mod step;
