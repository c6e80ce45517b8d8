//! Row sources: what a streaming writer pulls its chunks from.
//!
//! A writer asks a [`RowSource`] to fill one chunk at a time, so a derived dataset (a subset of
//! episodes, a tiling to full scale, an augmentation) is written without being materialised.

use super::{Dataset, Layout};

/// A dataset that can fill any run of rows of its arrays on demand.
pub trait RowSource: Sync {
    /// The observation layout.
    fn layout(&self) -> &Layout;
    /// Number of transitions.
    fn n_rows(&self) -> usize;
    /// Index of each episode's last transition.
    fn episode_ends(&self) -> Vec<i64>;
    /// Which copy each episode is, when the data is augmented.
    fn provenance(&self) -> Option<Vec<super::EpisodeProvenance>> {
        None
    }
    /// Fills `out` (a whole number of rows) with observations starting at row `start`.
    fn fill_obs(&self, start: usize, out: &mut [f32]);
    /// Fills `out` with actions starting at row `start`.
    fn fill_actions(&self, start: usize, out: &mut [f32]);
    /// Fills `out` with rewards starting at row `start`.
    fn fill_rewards(&self, start: usize, out: &mut [f32]);
    /// Fills `out` with timeouts starting at row `start`.
    fn fill_timeouts(&self, start: usize, out: &mut [bool]);
}

impl RowSource for Dataset {
    fn layout(&self) -> &Layout {
        self.layout()
    }
    fn n_rows(&self) -> usize {
        self.n_transitions()
    }
    fn episode_ends(&self) -> Vec<i64> {
        Dataset::episode_ends(self)
    }
    fn provenance(&self) -> Option<Vec<super::EpisodeProvenance>> {
        Dataset::provenance(self).map(<[_]>::to_vec)
    }
    fn fill_obs(&self, start: usize, out: &mut [f32]) {
        let d = self.obs_dim();
        out.copy_from_slice(&self.observations()[start * d..start * d + out.len()]);
    }
    fn fill_actions(&self, start: usize, out: &mut [f32]) {
        let a = self.action_dim();
        out.copy_from_slice(&self.actions()[start * a..start * a + out.len()]);
    }
    fn fill_rewards(&self, start: usize, out: &mut [f32]) {
        out.copy_from_slice(&self.rewards()[start..start + out.len()]);
    }
    fn fill_timeouts(&self, start: usize, out: &mut [bool]) {
        out.copy_from_slice(&self.timeouts()[start..start + out.len()]);
    }
}

/// A dataset made of whole episodes of another, in a given order (repeats allowed).
///
/// Serves as the subset writer (selected episodes) and as the tiler of `sift bench tile`.
#[derive(Debug)]
pub struct Tiled<'a> {
    src: &'a Dataset,
    /// Source episode of each output episode.
    episodes: Vec<usize>,
    /// Output row where each output episode starts, plus the total at the end.
    starts: Vec<usize>,
}

impl<'a> Tiled<'a> {
    /// Output episodes are `src`'s episodes `episodes[0], episodes[1], ...`.
    ///
    /// Indices past the end of `src` are skipped.
    pub fn new(src: &'a Dataset, episodes: Vec<usize>) -> Self {
        let episodes: Vec<usize> = episodes
            .into_iter()
            .filter(|&e| e < src.n_episodes())
            .collect();
        let mut starts = Vec::with_capacity(episodes.len() + 1);
        let mut next = 0;
        starts.push(0);
        for &e in &episodes {
            next += src.episodes()[e].len;
            starts.push(next);
        }
        Tiled {
            src,
            episodes,
            starts,
        }
    }

    /// Repeats `src`'s episodes cyclically until at least `n_transitions` rows (whole episodes).
    pub fn to_transitions(src: &'a Dataset, n_transitions: usize) -> Self {
        let mut episodes = Vec::new();
        let mut rows = 0;
        let n_src = src.n_episodes();
        while rows < n_transitions && n_src > 0 {
            let e = episodes.len() % n_src;
            rows += src.episodes()[e].len;
            episodes.push(e);
        }
        Tiled::new(src, episodes)
    }

    /// Source episode of each output episode.
    pub fn source_episodes(&self) -> &[usize] {
        &self.episodes
    }

    /// Calls `f(dst_offset_rows, src_row, n_rows)` for the contiguous source runs covering
    /// output rows `start..start + n`.
    fn for_runs(&self, start: usize, n: usize, mut f: impl FnMut(usize, usize, usize)) {
        let end = start + n;
        let mut k = self
            .starts
            .partition_point(|&s| s <= start)
            .saturating_sub(1);
        let mut row = start;
        while row < end && k < self.episodes.len() {
            let ep = self.src.episodes()[self.episodes[k]];
            let offset = row - self.starts[k];
            let take = (ep.len - offset).min(end - row);
            f(row - start, ep.start + offset, take);
            row += take;
            k += 1;
        }
    }
}

impl RowSource for Tiled<'_> {
    fn layout(&self) -> &Layout {
        self.src.layout()
    }
    fn n_rows(&self) -> usize {
        self.starts.last().copied().unwrap_or(0)
    }
    fn episode_ends(&self) -> Vec<i64> {
        self.starts[1..].iter().map(|&s| s as i64 - 1).collect()
    }
    fn provenance(&self) -> Option<Vec<super::EpisodeProvenance>> {
        let p = self.src.provenance()?;
        Some(self.episodes.iter().map(|&e| p[e]).collect())
    }
    fn fill_obs(&self, start: usize, out: &mut [f32]) {
        let d = self.src.obs_dim();
        let obs = self.src.observations();
        self.for_runs(start, out.len() / d, |dst, src, n| {
            out[dst * d..(dst + n) * d].copy_from_slice(&obs[src * d..(src + n) * d]);
        });
    }
    fn fill_actions(&self, start: usize, out: &mut [f32]) {
        let a = self.src.actions();
        let w = self.src.action_dim();
        self.for_runs(start, out.len() / w, |dst, src, n| {
            out[dst * w..(dst + n) * w].copy_from_slice(&a[src * w..(src + n) * w]);
        });
    }
    fn fill_rewards(&self, start: usize, out: &mut [f32]) {
        let r = self.src.rewards();
        self.for_runs(start, out.len(), |dst, src, n| {
            out[dst..dst + n].copy_from_slice(&r[src..src + n]);
        });
    }
    fn fill_timeouts(&self, start: usize, out: &mut [bool]) {
        let t = self.src.timeouts();
        self.for_runs(start, out.len(), |dst, src, n| {
            out[dst..dst + n].copy_from_slice(&t[src..src + n]);
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testutil::synthetic_push;

    #[test]
    fn tiled_rows_come_from_the_right_episodes() {
        let ds = synthetic_push(3, 4);
        let tiled = Tiled::new(&ds, vec![2, 0, 2]);
        assert_eq!(tiled.n_rows(), 12);
        assert_eq!(tiled.episode_ends(), vec![3, 7, 11]);
        let mut r = vec![0.0; 12];
        tiled.fill_rewards(0, &mut r);
        assert_eq!(r[0], ds.rewards()[8]);
        assert_eq!(r[4], ds.rewards()[0]);
        // A window that straddles an episode boundary.
        let d = ds.obs_dim();
        let mut obs = vec![0.0; 3 * d];
        tiled.fill_obs(3, &mut obs);
        assert_eq!(&obs[..d], ds.obs_row(11));
        assert_eq!(&obs[d..2 * d], ds.obs_row(0));
        let mut t = vec![false; 12];
        tiled.fill_timeouts(0, &mut t);
        assert_eq!(
            t.iter().filter(|&&x| x).count(),
            3,
            "one timeout per episode"
        );
    }

    #[test]
    fn tiling_reaches_the_requested_size_in_whole_episodes() {
        let ds = synthetic_push(3, 4);
        let tiled = Tiled::to_transitions(&ds, 30);
        assert_eq!(tiled.n_rows(), 32);
        assert_eq!(tiled.source_episodes()[..4], [0, 1, 2, 0]);
    }
}
