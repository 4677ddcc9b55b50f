//! Run files on disk: the HDF5 writer (a [`crate::run::protocol::Sink`]) and the readers, result
//! tables, and how every output is published whole under one writer's lock.

pub mod export;
pub mod frames;
pub mod h5md;
pub mod map;
pub mod publish;
pub mod runfile;
pub mod tables;
pub mod writer;
