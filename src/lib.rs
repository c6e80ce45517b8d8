//! Sift: find the expert inside mixed-quality offline TriFinger robot datasets.
//!
//! The library is the whole product minus the user interface: data formats, task geometry and
//! symmetry, statistics, the expert filter and its MLP engine, behavioural cloning, export, and
//! [`workspace`], the layer both front ends use. It never prints, never touches a UI, and takes
//! every random seed explicitly; `src/cli` and `src/app` are thin layers over it. See
//! `docs/ARCHITECTURE.md`.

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
#[doc(hidden)]
pub mod testing;
pub mod trifinger;
pub mod workspace;

pub use dataset::{Dataset, Episode, Layout, LayoutKind, Task};
pub use error::{Result, SiftError};
