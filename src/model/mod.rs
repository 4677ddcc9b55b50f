//! Pure laws and state: what a contact, a plate and an integrator are, with no loops over
//! particles, no files and no configuration text. Every layer above may use it; it uses none.

pub mod contact;
pub mod drive;
pub mod hertz;
pub mod integrate;
pub mod law;
pub mod laws;
pub mod rng;
pub mod state;
pub mod wall;
