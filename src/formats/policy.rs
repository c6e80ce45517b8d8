//! The policy directory that `sift train-bc` writes and `sift act` reads:
//!
//! ```text
//! POLICY_DIR/
//!   policy.json           layout, normalisation, provenance (bc::PolicyMeta)
//!   policy.safetensors    the BatchNorm-folded network (nn::to_safetensors, spec in metadata)
//!   training.json         config, episode split, loss curves (when written by train-bc)
//!   pretrained/           the policy at the end of augmented pretraining (same two files)
//! ```
//!
//! The directory is written beside its target and renamed into place (formats::atomic), so a
//! reader sees all of it or none.

use std::path::Path;

use super::Overwrite;
use super::atomic;
use crate::bc::{Policy, PolicyMeta};
use crate::error::{Result, SiftError};

/// Name of the metadata file.
pub const META_FILE: &str = "policy.json";
/// Name of the weights file.
pub const WEIGHTS_FILE: &str = "policy.safetensors";
/// Name of the training record.
pub const TRAINING_FILE: &str = "training.json";
/// Sub-directory of the pretrained (phase 1) policy.
pub const PRETRAINED_DIR: &str = "pretrained";

fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|e| SiftError::io(path, "writing", e))
}

fn write_parts(dir: &Path, policy: &Policy) -> Result<()> {
    let meta_path = dir.join(META_FILE);
    let json = serde_json::to_string_pretty(policy.meta()).map_err(|e| SiftError::PolicyFile {
        path: meta_path.clone(),
        message: e.to_string(),
    })?;
    write_bytes(&meta_path, json.as_bytes())?;
    write_bytes(
        &dir.join(WEIGHTS_FILE),
        &crate::nn::to_safetensors(policy.net())?,
    )
}

/// Writes a policy directory atomically: the policy, its pretrained predecessor and the
/// training record, if given.
pub fn write_policy(
    dir: &Path,
    policy: &Policy,
    pretrained: Option<&Policy>,
    training: Option<&crate::bc::TrainingRecord>,
    overwrite: Overwrite,
) -> Result<()> {
    atomic::write_dir(dir, overwrite, |tmp| {
        write_parts(tmp, policy)?;
        if let Some(p) = pretrained {
            let sub = tmp.join(PRETRAINED_DIR);
            std::fs::create_dir(&sub).map_err(|e| SiftError::io(&sub, "creating", e))?;
            write_parts(&sub, p)?;
        }
        if let Some(t) = training {
            let path = tmp.join(TRAINING_FILE);
            let json = serde_json::to_string_pretty(t).map_err(|e| SiftError::PolicyFile {
                path: path.clone(),
                message: e.to_string(),
            })?;
            write_bytes(&path, json.as_bytes())?;
        }
        Ok(())
    })
}

/// Reads a policy directory (or its `pretrained/` sub-directory), checking that the metadata and
/// the weights fit together.
pub fn read_policy(dir: &Path) -> Result<Policy> {
    if !dir.is_dir() {
        return Err(if dir.exists() {
            SiftError::PolicyFile {
                path: dir.to_path_buf(),
                message: "not a directory (a policy is a directory with policy.json and \
                          policy.safetensors)"
                    .into(),
            }
        } else {
            SiftError::NotFound {
                path: dir.to_path_buf(),
            }
        });
    }
    let meta_path = dir.join(META_FILE);
    let bytes = std::fs::read(&meta_path).map_err(|e| SiftError::io(&meta_path, "reading", e))?;
    let meta: PolicyMeta = serde_json::from_slice(&bytes).map_err(|e| SiftError::PolicyFile {
        path: meta_path.clone(),
        message: e.to_string(),
    })?;
    let weights_path = dir.join(WEIGHTS_FILE);
    let bytes =
        std::fs::read(&weights_path).map_err(|e| SiftError::io(&weights_path, "reading", e))?;
    let net = crate::nn::from_safetensors(&bytes).map_err(|e| SiftError::PolicyFile {
        path: weights_path.clone(),
        message: e.to_string(),
    })?;
    Policy::new(meta, net).map_err(|e| SiftError::PolicyFile {
        path: meta_path,
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bc::tests::{run, small_config, teacher_dataset};
    use crate::dataset::ACTION_DIM;

    #[test]
    fn the_written_policy_directory_reads_back_to_the_same_actions() {
        let ds = teacher_dataset(5, 60, 8);
        let mut out = run(&ds, &small_config(30, true));
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("p");
        write_policy(
            &target,
            &out.policy,
            out.pretrained.as_ref(),
            Some(&crate::bc::TrainingRecord::new(
                &ds,
                &small_config(30, true),
                &out,
            )),
            crate::formats::Overwrite::Refuse,
        )
        .unwrap();
        let mut back = read_policy(&target).unwrap();
        assert_eq!(back.meta(), out.policy.meta());
        let obs = &ds.observations()[..11 * ds.obs_dim()];
        let mut a = vec![0.0f32; 11 * ACTION_DIM];
        let mut b = a.clone();
        out.policy.act(obs, &mut a).unwrap();
        back.act(obs, &mut b).unwrap();
        assert_eq!(a, b);
        let pre = read_policy(&target.join("pretrained")).unwrap();
        assert_eq!(pre.meta().obs_mean, out.policy.meta().obs_mean);
        // A policy.json that does not fit its weights is refused, naming the file.
        let mut meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(target.join("policy.json")).unwrap()).unwrap();
        meta["obs_std"][3] = serde_json::json!(0.0);
        std::fs::write(target.join("policy.json"), meta.to_string()).unwrap();
        let err = read_policy(&target).unwrap_err().to_string();
        assert!(
            err.contains("policy.json") && err.contains("obs_std[3]"),
            "{err}"
        );
    }
}
