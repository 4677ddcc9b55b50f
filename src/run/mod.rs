//! Running a scene: the protocol (insert, relax, warm up, measure), the observers that sample
//! the bed, and checkpoints; and few-body experiments (collisions placed by hand). It writes through its [`protocol::Sink`], never to a file itself.

pub mod checkpoint;
pub mod experiment;
pub mod lifecycle;
pub mod observe;
pub mod protocol;
pub mod snapshot;
