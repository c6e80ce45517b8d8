//! Ground-truth labels from a `<name>.labels.csv` sidecar: which policy made each episode.
//!
//! Real datasets never have them; the simulated ones in `shared/data` do, and Sift uses them to
//! score its selection. Parsing works on bytes (the file is read in `formats/`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::Dataset;
use crate::error::{Result, SiftError};

/// One row of the labels file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLabel {
    /// Episode index in the dataset file.
    pub episode: usize,
    /// Name of the policy that made the episode.
    pub policy: String,
    /// Whether that policy is the expert.
    pub is_expert: bool,
    /// The episode's return as the generator recorded it, if present.
    pub return_: Option<f64>,
    /// Success at the last step as the generator recorded it, if present.
    pub success: Option<bool>,
    /// Mean momentary success as the generator recorded it, if present.
    pub mean_momentary_success: Option<f64>,
    /// Number of steps, if present.
    pub n_steps: Option<usize>,
    /// First transition, if present.
    pub start: Option<usize>,
}

/// All labels of a dataset, indexed by episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Labels {
    /// The file they came from.
    pub path: PathBuf,
    /// One per episode, sorted by episode index, indices 0..n.
    pub rows: Vec<EpisodeLabel>,
}

fn column(headers: &csv::StringRecord, name: &str) -> Option<usize> {
    headers.iter().position(|h| h.trim() == name)
}

impl Labels {
    /// Parses the CSV text of a labels file.
    ///
    /// Required columns: `episode`, `is_expert`; `policy`, `return`, `success`,
    /// `mean_momentary_success`, `n_steps` and `start` are used when present. Episode indices must
    /// be 0..n, each once.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Self> {
        let err = |message: String| SiftError::Labels {
            path: path.to_path_buf(),
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(bytes);
        let headers = reader
            .headers()
            .map_err(|e| err(format!("cannot read the header: {e}")))?
            .clone();
        let episode_col = column(&headers, "episode")
            .ok_or_else(|| err("no 'episode' column in the header".into()))?;
        let expert_col = column(&headers, "is_expert")
            .ok_or_else(|| err("no 'is_expert' column in the header".into()))?;
        let policy_col = column(&headers, "policy");
        let return_col = column(&headers, "return");
        let success_col = column(&headers, "success");
        let mms_col = column(&headers, "mean_momentary_success");
        let steps_col = column(&headers, "n_steps");
        let start_col = column(&headers, "start");

        let mut rows = Vec::new();
        for (i, record) in reader.records().enumerate() {
            let line = i + 2;
            let record = record.map_err(|e| err(format!("line {line}: {e}")))?;
            let get = |col: usize, name: &str| -> Result<&str> {
                record
                    .get(col)
                    .ok_or_else(|| err(format!("line {line}: missing column '{name}'")))
            };
            let parse_num = |col: Option<usize>, name: &str| -> Result<Option<f64>> {
                match col {
                    None => Ok(None),
                    Some(c) => {
                        let s = get(c, name)?;
                        if s.is_empty() {
                            return Ok(None);
                        }
                        let v: f64 = s.parse().map_err(|_| {
                            err(format!(
                                "line {line}: column '{name}' is not a number: '{s}'"
                            ))
                        })?;
                        Ok(Some(v))
                    }
                }
            };
            let parse_index = |col: Option<usize>, name: &str| -> Result<Option<usize>> {
                match col {
                    None => Ok(None),
                    Some(c) => {
                        let s = get(c, name)?;
                        s.parse().map(Some).map_err(|_| {
                            err(format!(
                                "line {line}: column '{name}' is not a non-negative integer: '{s}'"
                            ))
                        })
                    }
                }
            };
            let parse_bool = |col: usize, name: &str| -> Result<bool> {
                match get(col, name)? {
                    "1" | "true" | "True" => Ok(true),
                    "0" | "false" | "False" => Ok(false),
                    s => Err(err(format!(
                        "line {line}: column '{name}' is not 0/1: '{s}'"
                    ))),
                }
            };
            rows.push(EpisodeLabel {
                episode: parse_index(Some(episode_col), "episode")?.unwrap_or(0),
                policy: match policy_col {
                    Some(c) => get(c, "policy")?.to_string(),
                    None => String::new(),
                },
                is_expert: parse_bool(expert_col, "is_expert")?,
                return_: parse_num(return_col, "return")?,
                success: match success_col {
                    Some(c) if !get(c, "success")?.is_empty() => Some(parse_bool(c, "success")?),
                    _ => None,
                },
                mean_momentary_success: parse_num(mms_col, "mean_momentary_success")?,
                n_steps: parse_index(steps_col, "n_steps")?,
                start: parse_index(start_col, "start")?,
            });
        }
        rows.sort_by_key(|r| r.episode);
        for (i, r) in rows.iter().enumerate() {
            if r.episode != i {
                return Err(err(format!(
                    "episode indices must be 0..{} each once, but index {} {}",
                    rows.len(),
                    if r.episode < i { r.episode } else { i },
                    if r.episode < i {
                        "appears twice"
                    } else {
                        "is missing"
                    }
                )));
            }
        }
        Ok(Labels {
            path: path.to_path_buf(),
            rows,
        })
    }

    /// Checks that the labels describe this dataset and returns the labels of its episodes.
    ///
    /// For a full load the counts must agree; for a partial load (a range of episodes) the file
    /// must cover that range. Where the file has `start` and `n_steps`, they must match too.
    pub fn for_dataset(&self, ds: &Dataset) -> Result<&[EpisodeLabel]> {
        let err = |message: String| SiftError::Labels {
            path: self.path.clone(),
            message,
        };
        let origin = ds.origin();
        let first = origin.first_episode;
        let n = ds.n_episodes();
        let partial = first > 0 || origin.partial;
        if !partial && self.rows.len() != n {
            return Err(err(format!(
                "{} labelled episodes, but the dataset has {n}",
                self.rows.len()
            )));
        }
        if first + n > self.rows.len() {
            return Err(err(format!(
                "{} labelled episodes, but the dataset reaches episode {}",
                self.rows.len(),
                first + n - 1
            )));
        }
        let rows = &self.rows[first..first + n];
        for (ep, label) in ds.episodes().iter().zip(rows) {
            if let Some(len) = label.n_steps
                && len != ep.len
            {
                return Err(err(format!(
                    "episode {}: n_steps is {len}, but the dataset's episode has {} steps",
                    label.episode, ep.len
                )));
            }
            if let Some(start) = label.start
                && start != origin.first_row + ep.start
            {
                return Err(err(format!(
                    "episode {}: start is {start}, but the dataset's episode starts at {}",
                    label.episode,
                    origin.first_row + ep.start
                )));
            }
        }
        Ok(rows)
    }

    /// Renders the labels as CSV with the same columns as the shared files, renumbered from 0
    /// and with `start`/`end` recomputed for episodes of the given lengths.
    pub fn to_csv_subset(&self, episodes: &[usize], lens: &[usize]) -> String {
        let mut out = String::from(
            "episode,policy,is_expert,return,success,mean_momentary_success,n_steps,start,end\n",
        );
        let mut start = 0;
        for (new_index, (&e, &len)) in episodes.iter().zip(lens).enumerate() {
            let Some(r) = self.rows.get(e) else { continue };
            let opt = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_default();
            out.push_str(&format!(
                "{new_index},{},{},{},{},{},{len},{start},{}\n",
                r.policy,
                u8::from(r.is_expert),
                opt(r.return_),
                r.success
                    .map(|s| u8::from(s).to_string())
                    .unwrap_or_default(),
                opt(r.mean_momentary_success),
                start + len - 1,
            ));
            start += len;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testutil::synthetic_push;

    const CSV: &str = "episode,policy,is_expert,return,success,n_steps,start,end\n\
                       1,weak,0,1.5,0,4,4,7\n0,expert,1,2.5,1,4,0,3\n2,expert,1,3.0,1,4,8,11\n";

    #[test]
    fn parses_and_matches() {
        let labels = Labels::parse(Path::new("l.csv"), CSV.as_bytes()).unwrap();
        assert_eq!(labels.rows.len(), 3);
        assert!(labels.rows[0].is_expert && !labels.rows[1].is_expert);
        assert_eq!(labels.rows[1].return_, Some(1.5));
        let ds = synthetic_push(3, 4);
        assert_eq!(labels.for_dataset(&ds).unwrap().len(), 3);
    }

    #[test]
    fn mismatches_are_errors() {
        let labels = Labels::parse(Path::new("l.csv"), CSV.as_bytes()).unwrap();
        let err = labels.for_dataset(&synthetic_push(2, 4)).unwrap_err();
        assert!(err.to_string().contains("3 labelled episodes"), "{err}");
        let err = labels.for_dataset(&synthetic_push(3, 5)).unwrap_err();
        assert!(err.to_string().contains("n_steps is 4"), "{err}");
        let dup = "episode,is_expert\n0,1\n0,0\n";
        let err = Labels::parse(Path::new("l.csv"), dup.as_bytes()).unwrap_err();
        assert!(err.to_string().contains("appears twice"), "{err}");
        let bad = "episode,is_expert\n0,maybe\n";
        let err = Labels::parse(Path::new("l.csv"), bad.as_bytes()).unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");
        let no_col = "index,is_expert\n0,1\n";
        assert!(Labels::parse(Path::new("l.csv"), no_col.as_bytes()).is_err());
    }

    #[test]
    fn subset_is_renumbered() {
        let labels = Labels::parse(Path::new("l.csv"), CSV.as_bytes()).unwrap();
        let csv = labels.to_csv_subset(&[2, 0], &[4, 4]);
        let back = Labels::parse(Path::new("s.csv"), csv.as_bytes()).unwrap();
        assert_eq!(back.rows.len(), 2);
        assert_eq!(back.rows[0].return_, Some(3.0));
        assert_eq!(back.rows[1].start, Some(4));
    }
}
