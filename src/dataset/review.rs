//! An analyst's review labels: `<stem>.review.csv`, which episodes they looked at and called
//! expert (1) or not (0).
//!
//! The columns are the labels sidecar's (`episode`, `is_expert`), so a subset of a labels file
//! is a valid review file; any other columns (`note`, `time`, a labels file's `policy`) are kept
//! as they are and written back. Parsing works on bytes (the file is read and written in
//! `formats/`). Episodes are file indices, as in the labels file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::Dataset;
use crate::error::{Result, SiftError};

/// One reviewed episode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReviewRow {
    /// The analyst's verdict.
    pub is_expert: bool,
    /// The values of the file's other columns, in [`Review::extra_columns`] order.
    pub extra: Vec<String>,
    /// The line of the file it came from (1 is the header), for errors; 0 when set in memory.
    pub line: usize,
}

/// A review file's content.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Review {
    /// Where it is read from and written to.
    pub path: PathBuf,
    /// The names of the columns other than `episode` and `is_expert`, in file order.
    pub extra_columns: Vec<String>,
    /// By file episode index (ascending: the order the file is written in).
    pub rows: BTreeMap<usize, ReviewRow>,
}

impl Review {
    /// No labels yet, to be written to `path`.
    pub fn empty(path: &Path) -> Self {
        Review {
            path: path.to_path_buf(),
            ..Review::default()
        }
    }

    /// Parses the CSV text of a review file. Required columns `episode` and `is_expert`
    /// (0 or 1); an episode twice is an error naming both lines.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Self> {
        let err = |line: Option<usize>, message: String| SiftError::Review {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(bytes);
        let headers = reader
            .headers()
            .map_err(|e| err(Some(1), format!("cannot read the header: {e}")))?
            .clone();
        let position = |name: &str| headers.iter().position(|h| h == name);
        let episode_col =
            position("episode").ok_or_else(|| err(Some(1), "no 'episode' column".into()))?;
        let expert_col =
            position("is_expert").ok_or_else(|| err(Some(1), "no 'is_expert' column".into()))?;
        let extra_cols: Vec<usize> = (0..headers.len())
            .filter(|&c| c != episode_col && c != expert_col)
            .collect();
        let mut review = Review {
            path: path.to_path_buf(),
            extra_columns: extra_cols.iter().map(|&c| headers[c].to_string()).collect(),
            rows: BTreeMap::new(),
        };
        for (i, record) in reader.records().enumerate() {
            let line = i + 2;
            let record = record.map_err(|e| err(Some(line), e.to_string()))?;
            let field = |c: usize, name: &str| {
                record
                    .get(c)
                    .ok_or_else(|| err(Some(line), format!("missing column '{name}'")))
            };
            let episode_text = field(episode_col, "episode")?;
            let episode: usize = episode_text.parse().map_err(|_| {
                err(
                    Some(line),
                    format!("episode is not a non-negative integer: '{episode_text}'"),
                )
            })?;
            let is_expert = match field(expert_col, "is_expert")? {
                "1" => true,
                "0" => false,
                other => {
                    return Err(err(
                        Some(line),
                        format!("is_expert must be 0 or 1, not '{other}'"),
                    ));
                }
            };
            let extra = extra_cols
                .iter()
                .map(|&c| record.get(c).unwrap_or_default().to_string())
                .collect();
            if let Some(first) = review.rows.get(&episode) {
                return Err(err(
                    Some(line),
                    format!(
                        "episode {episode} is reviewed twice (also line {})",
                        first.line
                    ),
                ));
            }
            review.rows.insert(
                episode,
                ReviewRow {
                    is_expert,
                    extra,
                    line,
                },
            );
        }
        Ok(review)
    }

    /// The labels of the dataset's episodes, by dataset episode (0-based in `ds`). Every episode
    /// of the file must exist: for a whole dataset it must be below its episode count; a
    /// partial load (a range of episodes) uses the rows in its range and keeps the others.
    pub fn for_dataset(&self, ds: &Dataset) -> Result<BTreeMap<usize, bool>> {
        let origin = ds.origin();
        let first = origin.first_episode;
        let n = ds.n_episodes();
        let partial = first > 0 || origin.partial;
        let mut labels = BTreeMap::new();
        for (&episode, row) in &self.rows {
            match episode.checked_sub(first).filter(|&e| e < n) {
                Some(e) => {
                    labels.insert(e, row.is_expert);
                }
                None if partial => {}
                None => {
                    return Err(SiftError::Review {
                        path: self.path.clone(),
                        line: (row.line > 0).then_some(row.line),
                        message: format!(
                            "episode {episode} does not exist: the dataset has {n} episodes"
                        ),
                    });
                }
            }
        }
        Ok(labels)
    }

    /// Sets (or, with `None`, removes) the label of file episode `episode`; a relabelled row
    /// keeps its other columns.
    pub fn set(&mut self, episode: usize, label: Option<bool>) {
        match label {
            None => {
                self.rows.remove(&episode);
            }
            Some(is_expert) => {
                let width = self.extra_columns.len();
                self.rows
                    .entry(episode)
                    .and_modify(|r| r.is_expert = is_expert)
                    .or_insert_with(|| ReviewRow {
                        is_expert,
                        extra: vec![String::new(); width],
                        line: 0,
                    });
            }
        }
    }

    /// The number of episodes reviewed as expert and as not expert.
    pub fn counts(&self) -> (usize, usize) {
        let experts = self.rows.values().filter(|r| r.is_expert).count();
        (experts, self.rows.len() - experts)
    }

    /// The file's text: `episode,is_expert` and the other columns, rows by episode.
    pub fn to_csv(&self) -> String {
        let mut writer = csv::Writer::from_writer(Vec::new());
        let mut header = vec!["episode", "is_expert"];
        header.extend(self.extra_columns.iter().map(String::as_str));
        // Writing to a Vec cannot fail; a failure would only lose the row, never panic.
        let _ = writer.write_record(&header);
        for (episode, row) in &self.rows {
            let mut record = vec![episode.to_string(), u8::from(row.is_expert).to_string()];
            record.extend(row.extra.iter().cloned());
            let _ = writer.write_record(&record);
        }
        String::from_utf8(writer.into_inner().unwrap_or_default()).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testutil::synthetic_push;

    fn parse(text: &str) -> Result<Review> {
        Review::parse(Path::new("r.review.csv"), text.as_bytes())
    }

    #[test]
    fn round_trip_keeps_extra_columns() {
        let text = "episode,note,is_expert,time\n2,looks odd,0,12:00\n0,,1,\n";
        let mut review = parse(text).unwrap();
        assert_eq!(review.counts(), (1, 1));
        assert_eq!(review.extra_columns, ["note", "time"]);
        review.set(1, Some(true));
        review.set(2, Some(true));
        let back = parse(&review.to_csv()).unwrap();
        assert_eq!(back.counts(), (3, 0));
        assert_eq!(back.rows[&2].extra, ["looks odd", "12:00"]);
        assert_eq!(back.rows[&1].extra, ["", ""]);
        review.set(2, None);
        assert_eq!(parse(&review.to_csv()).unwrap().rows.len(), 2);
    }

    #[test]
    fn a_labels_file_is_a_review_file() {
        let text = "episode,policy,is_expert,return\n0,expert,1,2.5\n1,weak,0,1.0\n";
        let review = parse(text).unwrap();
        let ds = synthetic_push(3, 4);
        let labels = review.for_dataset(&ds).unwrap();
        assert_eq!(
            labels.into_iter().collect::<Vec<_>>(),
            [(0, true), (1, false)]
        );
    }

    #[test]
    fn bad_input_names_file_and_line() {
        let err = parse("episode,is_expert\n0,1\n0,0\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("r.review.csv") && err.contains("line 3"),
            "{err}"
        );
        assert!(err.contains("twice (also line 2)"), "{err}");
        let err = parse("episode,is_expert\n0,yes\n").unwrap_err().to_string();
        assert!(err.contains("line 2") && err.contains("0 or 1"), "{err}");
        let err = parse("episode,is_expert\n-1,1\n").unwrap_err().to_string();
        assert!(err.contains("line 2"), "{err}");
        assert!(parse("ep,is_expert\n0,1\n").is_err());
        let review = parse("episode,is_expert\n0,1\n7,0\n").unwrap();
        let err = review
            .for_dataset(&synthetic_push(3, 4))
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 3") && err.contains("episode 7"), "{err}");
    }
}
