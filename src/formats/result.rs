//! Result files: the RESULT.json of `sift filter`, the minimal hand-written selection
//! `{"version": 1, "episodes": [{"index": 0, "selected": true}, ...]}`, and the per-step
//! p(expert) sidecar `<stem>.steps.safetensors` that lets the app plot an episode's curve.
//!
//! Indices in files are file episode indices; everything returned here is relative to the
//! loaded dataset (which may be an `--episodes` range of the file).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::Overwrite;
use crate::dataset::Dataset;
use crate::error::{Result, SiftError};
use crate::filter::FilterResult;
use crate::filter::run::RESULT_VERSION;
use crate::selection::{Overrides, SelectionEntry};

/// The tensor name of the per-step probabilities in the sidecar.
pub const STEPS_TENSOR: &str = "p_expert";

/// A minimal selection file (also what the app saves for a dataset without a filter run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionFile {
    /// Format version (1).
    pub version: u32,
    /// Threshold the analyst chose, when there was one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_conf: Option<f64>,
    /// Listed episodes; episodes not listed are not selected.
    pub episodes: Vec<SelectionEntry>,
    /// Manual decisions (already applied in `episodes`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<SelectionEntry>,
}

/// A result or selection file read against a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedResult {
    /// Where it came from.
    pub path: PathBuf,
    /// The whole filter result, when the file is one.
    pub filter: Option<FilterResult>,
    /// Selected as stored, per dataset episode.
    pub selected: Vec<bool>,
    /// Confidence (mean p(expert)) per dataset episode (filter results only).
    pub confidence: Option<Vec<f64>>,
    /// The stored threshold.
    pub theta_conf: Option<f64>,
    /// Manual decisions, by dataset episode.
    pub overrides: Overrides,
    /// Per-step p(expert) of every dataset transition, when the sidecar is present and fits.
    pub step_probabilities: Option<Vec<f32>>,
    /// Things that did not stop the load but that the user should hear of.
    pub warnings: Vec<String>,
}

fn bad(path: &Path, field: impl Into<String>, message: impl Into<String>) -> SiftError {
    SiftError::ResultFile {
        path: path.to_path_buf(),
        field: field.into(),
        message: message.into(),
    }
}

/// The conventional filter result beside a dataset: `<stem>.result.json` (the app opens it with
/// the dataset; the built-in sample ships one).
pub fn result_sidecar(dataset: &Path) -> PathBuf {
    super::sidecar(dataset, "result.json")
}

/// [`result_sidecar`] when that file exists.
pub fn existing_result_sidecar(dataset: &Path) -> Option<PathBuf> {
    let path = result_sidecar(dataset);
    path.is_file().then_some(path)
}

/// The sidecar of per-step probabilities beside a result file: `R.json` -> `R.steps.safetensors`.
pub fn steps_sidecar(result: &Path) -> PathBuf {
    let name = result
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = name.strip_suffix(".json").unwrap_or(&name);
    result.with_file_name(format!("{stem}.steps.safetensors"))
}

/// Maps file indices to dataset episodes; indices outside a partial load are dropped,
/// outside a whole file they are an error.
fn to_dataset_index(
    path: &Path,
    ds: &Dataset,
    field: String,
    index: usize,
) -> Result<Option<usize>> {
    let first = ds.origin().first_episode;
    let local = index.checked_sub(first).filter(|&i| i < ds.n_episodes());
    match local {
        Some(i) => Ok(Some(i)),
        None if ds.origin().partial => Ok(None),
        None => Err(bad(
            path,
            field,
            format!(
                "episode {index} is past the dataset's {} episodes",
                ds.n_episodes()
            ),
        )),
    }
}

/// Parses a result or selection file's bytes against `ds`.
pub fn parse_result(path: &Path, bytes: &[u8], ds: &Dataset) -> Result<LoadedResult> {
    let value: serde_json::Value =
        serde_json::from_slice(bytes).map_err(|e| bad(path, "(json)", e.to_string()))?;
    let version = value
        .get("version")
        .ok_or_else(|| bad(path, "version", "missing"))?
        .as_u64()
        .ok_or_else(|| bad(path, "version", "not a whole number"))?;
    if version != u64::from(RESULT_VERSION) {
        return Err(bad(
            path,
            "version",
            format!("{version}; this Sift reads version {RESULT_VERSION}"),
        ));
    }
    let n = ds.n_episodes();
    let mut loaded = LoadedResult {
        path: path.to_path_buf(),
        filter: None,
        selected: vec![false; n],
        confidence: None,
        theta_conf: None,
        overrides: Overrides::new(),
        step_probabilities: None,
        warnings: Vec::new(),
    };
    let mut seen = vec![false; n];
    let overrides: Vec<SelectionEntry>;
    if value.get("config").is_some() {
        let result: FilterResult = serde_json::from_value(value)
            .map_err(|e| bad(path, "(filter result)", e.to_string()))?;
        let mut confidence = vec![f64::NAN; n];
        for (k, e) in result.episodes.iter().enumerate() {
            let field = format!("episodes[{k}]");
            for (name, v) in [("confidence", e.confidence), ("min", e.min), ("p10", e.p10)] {
                if !(0.0..=1.0).contains(&v) {
                    return Err(bad(
                        path,
                        format!("{field}.{name}"),
                        format!("{v} is not a probability"),
                    ));
                }
            }
            if let Some(i) = to_dataset_index(path, ds, format!("{field}.index"), e.index)? {
                if std::mem::replace(&mut seen[i], true) {
                    return Err(bad(
                        path,
                        format!("{field}.index"),
                        format!("episode {} listed twice", e.index),
                    ));
                }
                confidence[i] = e.confidence;
                loaded.selected[i] = e.selected;
            }
        }
        if let Some(missing) = seen.iter().position(|&s| !s) {
            return Err(bad(
                path,
                "episodes",
                format!(
                    "no score for episode {} (the result has {} episodes, the dataset {n})",
                    missing + ds.origin().first_episode,
                    result.episodes.len()
                ),
            ));
        }
        if !result.theta_conf.is_finite() {
            return Err(bad(path, "theta_conf", "not a finite number"));
        }
        loaded.theta_conf = Some(result.theta_conf);
        loaded.confidence = Some(confidence);
        overrides = result.overrides.clone();
        loaded.filter = Some(result);
    } else {
        let file: SelectionFile =
            serde_json::from_value(value).map_err(|e| bad(path, "(selection)", e.to_string()))?;
        for (k, e) in file.episodes.iter().enumerate() {
            let field = format!("episodes[{k}].index");
            if let Some(i) = to_dataset_index(path, ds, field.clone(), e.index)? {
                if std::mem::replace(&mut seen[i], true) {
                    return Err(bad(
                        path,
                        field,
                        format!("episode {} listed twice", e.index),
                    ));
                }
                loaded.selected[i] = e.selected;
            }
        }
        loaded.theta_conf = file.theta_conf.filter(|t| t.is_finite());
        overrides = file.overrides;
    }
    for (k, o) in overrides.iter().enumerate() {
        if let Some(i) = to_dataset_index(path, ds, format!("overrides[{k}].index"), o.index)? {
            loaded.overrides.insert(i, o.selected);
        }
    }
    Ok(loaded)
}

/// Reads a result or selection file and, beside a filter result, its per-step sidecar.
pub fn read_result(path: &Path, ds: &Dataset) -> Result<LoadedResult> {
    let bytes = std::fs::read(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => SiftError::NotFound {
            path: path.to_path_buf(),
        },
        _ => SiftError::io(path, "reading", e),
    })?;
    let mut loaded = parse_result(path, &bytes, ds)?;
    let sidecar = steps_sidecar(path);
    if loaded.filter.is_some() && sidecar.is_file() {
        match read_steps(&sidecar, ds.n_transitions()) {
            Ok(p) => loaded.step_probabilities = Some(p),
            Err(e) => loaded
                .warnings
                .push(format!("per-step curves unavailable: {e}")),
        }
    }
    Ok(loaded)
}

/// Reads a per-step sidecar that must hold exactly `n_transitions` probabilities.
pub fn read_steps(path: &Path, n_transitions: usize) -> Result<Vec<f32>> {
    let bytes = std::fs::read(path).map_err(|e| SiftError::io(path, "reading", e))?;
    let tensors = safetensors::SafeTensors::deserialize(&bytes)
        .map_err(|e| bad(path, "(safetensors)", e.to_string()))?;
    let view = tensors
        .tensor(STEPS_TENSOR)
        .map_err(|e| bad(path, STEPS_TENSOR, e.to_string()))?;
    if view.dtype() != safetensors::Dtype::F32 || view.shape() != [n_transitions] {
        return Err(bad(
            path,
            STEPS_TENSOR,
            format!(
                "{:?} {:?}, expected F32 [{n_transitions}] (one per transition)",
                view.dtype(),
                view.shape()
            ),
        ));
    }
    let p: Vec<f32> = view
        .data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    if let Some(row) = p.iter().position(|v| !(0.0..=1.0).contains(v)) {
        return Err(bad(
            path,
            STEPS_TENSOR,
            format!("row {row}: {} is not a probability", p[row]),
        ));
    }
    Ok(p)
}

/// Writes a filter result and, when given, its per-step sidecar (each atomically; the sidecar
/// first, so a result never points at a missing or stale sidecar of an earlier run).
pub fn write_result(
    path: &Path,
    result: &FilterResult,
    step_probabilities: Option<&[f32]>,
    overwrite: Overwrite,
) -> Result<()> {
    let json = serde_json::to_string_pretty(result).map_err(|e| SiftError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let sidecar = steps_sidecar(path);
    if let Some(p) = step_probabilities {
        let bytes: Vec<u8> = p.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view =
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![p.len()], &bytes)
                .map_err(|e| SiftError::Write {
                    path: sidecar.clone(),
                    message: e.to_string(),
                })?;
        let metadata = HashMap::from([("dataset".to_string(), result.dataset.clone())]);
        let data = safetensors::serialize([(STEPS_TENSOR, view)], Some(metadata)).map_err(|e| {
            SiftError::Write {
                path: sidecar.clone(),
                message: e.to_string(),
            }
        })?;
        super::atomic::write_file(&sidecar, Overwrite::Replace, |f| {
            use std::io::Write;
            f.write_all(&data)
                .map_err(|e| SiftError::io(&sidecar, "writing", e))
        })?;
    }
    super::write_text(path, &json, overwrite)
}

/// Writes a minimal selection file atomically.
pub fn write_selection(path: &Path, selection: &SelectionFile, overwrite: Overwrite) -> Result<()> {
    let json = serde_json::to_string_pretty(selection).map_err(|e| SiftError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    super::write_text(path, &json, overwrite)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testutil::synthetic_push;

    fn parse(json: &str, ds: &Dataset) -> Result<LoadedResult> {
        parse_result(Path::new("r.json"), json.as_bytes(), ds)
    }

    #[test]
    fn minimal_selection() {
        let ds = synthetic_push(4, 5);
        let r = parse(
            r#"{"version": 1, "episodes": [{"index": 2, "selected": true}, {"index": 0, "selected": false}]}"#,
            &ds,
        )
        .unwrap();
        assert_eq!(r.selected, [false, false, true, false]);
        assert!(r.confidence.is_none() && r.filter.is_none());
    }

    #[test]
    fn bad_selections_name_the_field() {
        let ds = synthetic_push(4, 5);
        let cases = [
            (r#"{"episodes": []}"#, "version"),
            (r#"{"version": 2, "episodes": []}"#, "version"),
            (
                r#"{"version": 1, "episodes": [{"index": 9, "selected": true}]}"#,
                "episodes[0].index",
            ),
            (
                r#"{"version": 1, "episodes": [{"index": 1, "selected": true}, {"index": 1, "selected": false}]}"#,
                "episodes[1].index",
            ),
            (
                r#"{"version": 1, "episodes": [{"index": 1}]}"#,
                "(selection)",
            ),
            (
                r#"{"version": 1, "episodes": [], "overrides": [{"index": 7, "selected": true}]}"#,
                "overrides[0].index",
            ),
            ("{", "(json)"),
        ];
        for (json, field) in cases {
            let err = parse(json, &ds).unwrap_err();
            let msg = err.to_string();
            assert!(msg.contains(field), "{json}: {msg}");
            assert!(msg.starts_with("r.json: result file"), "{msg}");
        }
    }

    #[test]
    fn steps_sidecar_name_and_check() {
        assert_eq!(
            steps_sidecar(Path::new("/a/R.json")),
            Path::new("/a/R.steps.safetensors")
        );
        assert_eq!(
            steps_sidecar(Path::new("x")),
            Path::new("x.steps.safetensors")
        );
    }
}
