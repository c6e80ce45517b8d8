//! Sift: find the expert inside mixed-quality offline TriFinger robot datasets.
//!
//! The library is the whole product minus the user interface: data formats, task geometry,
//! statistics and (in later modules) the filter, behavioural cloning and export. It never prints,
//! never touches a UI, and takes every random seed explicitly; `src/cli` and `src/app` are thin
//! layers over it. See `docs/ARCHITECTURE.md`.

pub mod bc;
pub mod dataset;
pub mod error;
pub mod export;
pub mod filter;
pub mod formats;
pub mod memory;
pub mod nn;
pub mod selection;
pub mod symmetry;
pub mod trifinger;

pub use dataset::{Dataset, Episode, Layout, LayoutKind, Task};
pub use error::{Result, SiftError};
