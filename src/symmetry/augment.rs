//! Augmentation: a dataset followed by its two rotated copies.
//!
//! Output episodes come in the order raw, -120, -240 (all raw episodes first, then all -120
//! copies, then all -240 copies), each episode whole and contiguous, so `episode_ends`, `timeouts`
//! and the previous-action field stay consistent. Each output episode records which copy it is and
//! which input episode it came from.

use rayon::prelude::*;

use super::{Rotation, Symmetry};
use crate::dataset::layout::ACTION_DIM;
use crate::dataset::{Dataset, Layout, Origin, RowSource};
use crate::error::Result;

pub use crate::dataset::EpisodeProvenance;

/// A row source and its rotated copies, computed on demand (a [`RowSource`] for streaming
/// writers). The source is a whole [`Dataset`] or any derived source, such as the selected
/// episodes of an export ([`crate::dataset::Tiled`]).
#[derive(Debug)]
pub struct Augmented<'a, S: RowSource + ?Sized = Dataset> {
    src: &'a S,
    symmetry: Symmetry,
    copies: Vec<Rotation>,
}

impl<'a, S: RowSource + ?Sized> Augmented<'a, S> {
    /// Raw + the -120 and -240 copies.
    pub fn new(src: &'a S) -> Self {
        Self::with_copies(src, Rotation::ALL.to_vec())
    }

    /// The given copies, in the given order.
    pub fn with_copies(src: &'a S, copies: Vec<Rotation>) -> Self {
        Augmented {
            src,
            symmetry: Symmetry::new(src.layout()),
            copies,
        }
    }

    /// The copies, in output order.
    pub fn copies(&self) -> &[Rotation] {
        &self.copies
    }

    /// Calls `f(out_offset_rows, rotation, src_row, n_rows)` for the runs of one copy covering
    /// output rows `start..start + n`.
    fn for_runs(&self, start: usize, n: usize, mut f: impl FnMut(usize, Rotation, usize, usize)) {
        let per_copy = self.src.n_rows();
        let mut row = start;
        let end = start + n;
        while row < end {
            let c = row / per_copy;
            let Some(&rotation) = self.copies.get(c) else {
                break;
            };
            let src_row = row % per_copy;
            let take = (per_copy - src_row).min(end - row);
            f(row - start, rotation, src_row, take);
            row += take;
        }
    }
}

impl Augmented<'_, Dataset> {
    /// Materialises the augmented dataset in memory (parallel over rows).
    pub fn to_dataset(&self) -> Result<Dataset> {
        let n = self.n_rows();
        let d = self.src.obs_dim();
        let mut obs = crate::memory::zeroed_vec::<f32>(n * d);
        let mut actions = crate::memory::zeroed_vec::<f32>(n * ACTION_DIM);
        const BLOCK_ROWS: usize = 4096;
        obs.par_chunks_mut(BLOCK_ROWS * d)
            .zip(actions.par_chunks_mut(BLOCK_ROWS * ACTION_DIM))
            .enumerate()
            .for_each(|(i, (o, a))| {
                self.fill_obs(i * BLOCK_ROWS, o);
                self.fill_actions(i * BLOCK_ROWS, a);
            });
        let mut rewards = vec![0.0; n];
        self.fill_rewards(0, &mut rewards);
        let mut timeouts = vec![false; n];
        self.fill_timeouts(0, &mut timeouts);
        let per_copy = self.src.episodes();
        let episodes = (0..self.copies.len())
            .flat_map(|c| {
                per_copy.iter().map(move |e| crate::dataset::Episode {
                    start: e.start + c * self.src.n_transitions(),
                    len: e.len,
                })
            })
            .collect();
        let origin = Origin {
            format: "augmented",
            partial: false,
            first_episode: 0,
            first_row: 0,
            ..self.src.origin().clone()
        };
        Dataset::new(
            self.src.layout().clone(),
            obs,
            actions,
            rewards,
            timeouts,
            episodes,
            origin,
        )?
        .with_provenance(self.provenance().unwrap_or_default())
    }
}

/// Raw + the two rotated copies of `ds`, in memory.
pub fn augment(ds: &Dataset) -> Result<Dataset> {
    if !ds.layout().is_trifinger() {
        return Err(crate::error::SiftError::InvalidArgument(
            "the rotated copies come from the TriFinger arena's 120-degree symmetry; this data \
             has a generic layout"
                .into(),
        ));
    }
    Augmented::new(ds).to_dataset()
}

impl<S: RowSource + ?Sized> RowSource for Augmented<'_, S> {
    fn layout(&self) -> &Layout {
        self.src.layout()
    }

    fn n_rows(&self) -> usize {
        self.src.n_rows() * self.copies.len()
    }

    fn episode_ends(&self) -> Vec<i64> {
        let n = self.src.n_rows() as i64;
        let ends = self.src.episode_ends();
        (0..self.copies.len() as i64)
            .flat_map(|c| ends.iter().map(move |e| e + c * n))
            .collect()
    }

    fn provenance(&self) -> Option<Vec<EpisodeProvenance>> {
        // A source that is itself augmented composes: its copies rotate further.
        let base: Vec<EpisodeProvenance> = match self.src.provenance() {
            Some(p) => p,
            None => (0..self.src.episode_ends().len())
                .map(|e| EpisodeProvenance {
                    rotation: Rotation::IDENTITY,
                    source_episode: e,
                })
                .collect(),
        };
        Some(
            self.copies
                .iter()
                .flat_map(|&r| {
                    base.iter().map(move |p| EpisodeProvenance {
                        rotation: r.compose(p.rotation),
                        source_episode: p.source_episode,
                    })
                })
                .collect(),
        )
    }

    fn fill_obs(&self, start: usize, out: &mut [f32]) {
        let d = self.src.layout().obs_dim();
        self.for_runs(start, out.len() / d, |dst, rotation, src, n| {
            let run = &mut out[dst * d..(dst + n) * d];
            // The source fills the run, which is then rotated row by row where it lies.
            self.src.fill_obs(src, run);
            if rotation != Rotation::IDENTITY {
                for row in run.chunks_exact_mut(d) {
                    self.symmetry.apply_obs_in_place(rotation, row);
                }
            }
        });
    }

    fn fill_actions(&self, start: usize, out: &mut [f32]) {
        let a = ACTION_DIM;
        self.for_runs(start, out.len() / a, |dst, rotation, src, n| {
            let run = &mut out[dst * a..(dst + n) * a];
            self.src.fill_actions(src, run);
            if rotation != Rotation::IDENTITY {
                let mut copy = [0.0f32; ACTION_DIM];
                for row in run.chunks_exact_mut(a) {
                    copy.copy_from_slice(row);
                    self.symmetry.apply_action(rotation, &copy, row);
                }
            }
        });
    }

    fn fill_rewards(&self, start: usize, out: &mut [f32]) {
        self.for_runs(start, out.len(), |dst, _, src, n| {
            self.src.fill_rewards(src, &mut out[dst..dst + n]);
        });
    }

    fn fill_timeouts(&self, start: usize, out: &mut [bool]) {
        self.for_runs(start, out.len(), |dst, _, src, n| {
            self.src.fill_timeouts(src, &mut out[dst..dst + n]);
        });
    }
}
