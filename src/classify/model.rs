//! The model file: versioned, self-describing JSON.
//!
//! ```text
//! { "format": "xtiond-classifier", "version": 1, "sha256": "<hex of the model's JSON>",
//!   "model": { "classes": [...], "kind": {"Svm": {features, params, standardiser, per_class}}
//!              | {"Cph": {cph, k, views, ...}}, "training": {config, data_hash, ...} } }
//! ```
//! The format and version are checked before the body is parsed, so a file from a future version
//! is reported as such; the SHA-256 of the body (its canonical re-serialisation, exact thanks to
//! serde_json's `float_roundtrip`) catches edits and corruption that still parse.

use super::calibrate::Calibration;
use super::knn::KnnModel;
pub use super::novelty::Novelty;
use super::svm::SvmModel;
use super::trees::TreesModel;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The `format` value of every model file.
pub const FORMAT: &str = "xtiond-classifier";
/// The version this build writes. Version 2 added the tree ensemble, the calibration and the
/// training clouds' voxel leaf; version 3 the unknown-object hypothesis ([`Novelty`]). Files
/// of versions 1 and 2 are still read: they have no unknown hypothesis.
pub const VERSION: u32 = 3;
/// The oldest version this build reads.
pub const MIN_VERSION: u32 = 1;
/// The most memory parsing a model file may take ([`crate::formats::json_bounds::parse_cost`],
/// beyond the text): 4 bytes for each byte of the largest file. A model file of numbers takes
/// 1–3.4 bytes per byte; one of tiny arrays or strings would take up to 16.
pub const MAX_PARSE_BYTES: u64 = 4 * crate::formats::file::MAX_MODEL_BYTES;

/// Model file failures.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("cannot read model file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("model file {path} is not valid JSON (corrupt or truncated?): {msg}")]
    NotJson { path: PathBuf, msg: String },
    #[error(
        "{path} is not an xtiond classifier model (format field {found:?}, expected {FORMAT:?})"
    )]
    WrongFormat { path: PathBuf, found: String },
    #[error("model file {path} has version {found}, this xtiond reads versions {MIN_VERSION} to {VERSION}")]
    WrongVersion { path: PathBuf, found: u64 },
    #[error("model file {path} is corrupt: {msg}")]
    Corrupt { path: PathBuf, msg: String },
    #[error("model file {path} checksum mismatch (stored {stored}, computed {computed}): edited or corrupt")]
    Checksum {
        path: PathBuf,
        stored: String,
        computed: String,
    },
    #[error("cannot write model file {path}: {msg}")]
    Write { path: PathBuf, msg: String },
}

/// How the model was trained (recorded for provenance).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// The training configuration (command-line choices, selected hyper-parameters).
    pub config: BTreeMap<String, String>,
    /// SHA-256 over the training files (class, file name, bytes; sorted).
    pub data_hash: String,
    pub n_samples: usize,
    pub per_class: BTreeMap<String, usize>,
    /// Cross-validation summary of the selected configuration (training data only).
    pub cv: Option<BTreeMap<String, f64>>,
    pub xtiond_version: String,
    /// The folders it was trained on, with their role (a site: the cell the daemon runs in,
    /// whose placements fitted the threshold and the unknown-object calibration) and hashes.
    /// Empty in files written before sources were recorded.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sources: Vec<super::dataset::Source>,
}

/// The classifier kinds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ModelKind {
    Svm(SvmModel),
    Cph(KnnModel),
    /// Linear opinion pool of an SVM and a CPH k-NN (see [`EnsembleModel`]).
    Ensemble(EnsembleModel),
    /// Extremely randomized trees ([`super::trees`]).
    Trees(TreesModel),
}

/// p = svm_weight · p_svm + (1 − svm_weight) · p_cph; the yaw comes from the CPH part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnsembleModel {
    pub svm: SvmModel,
    pub cph: KnnModel,
    /// Weight of the SVM's probabilities, in [0, 1] (chosen by cross-validation).
    pub svm_weight: f64,
}

fn validate_svm(s: &SvmModel, n: usize) -> Result<(), String> {
    if s.per_class.len() != n {
        return Err(format!("{} SVMs for {n} classes", s.per_class.len()));
    }
    let d = s.features.len();
    if s.standardiser.mean.len() != d || s.standardiser.std.len() != d {
        return Err(format!(
            "standardiser has {} values, feature set {} has {d}",
            s.standardiser.mean.len(),
            s.features
        ));
    }
    if s.standardiser.std.iter().any(|v| v.is_nan() || *v <= 0.0) {
        return Err("non-positive standard deviation".into());
    }
    Ok(())
}

fn validate_cph(k: &KnnModel, n: usize) -> Result<(), String> {
    k.cph.validate().map_err(|e| e.to_string())?;
    if k.k == 0 {
        return Err("k-NN with k = 0 (no neighbour would vote)".into());
    }
    if k.dims != k.cph.len()
        || k.views.len() != k.dims * k.view_class.len()
        || k.view_angle.len() != k.view_class.len()
        || k.n_classes != n
        || k.view_class.iter().any(|&c| c as usize >= n)
        || k.view_class.is_empty()
    {
        return Err("inconsistent k-NN view table".into());
    }
    Ok(())
}

/// A classifier model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    pub classes: Vec<String>,
    pub kind: ModelKind,
    pub training: TrainingInfo,
    /// Voxel leaf (m) of the training clouds' lattice (every point the centre of one occupied
    /// cell), found in the data by [`super::dataset::lattice_leaf`]: the daemon builds each
    /// cluster's classification cloud at this leaf ([`super::cloud`]). None: the training clouds
    /// were not on a lattice (the daemon then passes the segmentation's voxel points).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leaf: Option<f32>,
    /// Temperature and decision threshold fitted on placement-grouped out-of-fold scores.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
    /// The unknown-object hypothesis (version 3; None: the model names every object it is sure
    /// of and has no "unknown").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub novelty: Option<Novelty>,
}

#[derive(Serialize)]
struct FileOut<'a> {
    format: &'static str,
    version: u32,
    sha256: String,
    model: &'a Model,
}

fn body_hash(m: &Model) -> Result<String, serde_json::Error> {
    let s = serde_json::to_string(m)?;
    Ok(hex(&Sha256::digest(s.as_bytes())))
}

/// The model body's bytes as [`Model::save`] writes them: everything after `"model":` up to
/// the file's closing brace (`model` is the last field). None if the text does not end so.
fn raw_body(text: &str) -> Option<&[u8]> {
    let t = text.trim_end();
    let start = t.find("\"model\":")? + "\"model\":".len();
    let end = t.len().checked_sub(1)?;
    (t.ends_with('}') && start <= end).then(|| &t.as_bytes()[start..end])
}

/// Lower-case hex.
pub fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

impl Model {
    /// Checks internal consistency (class counts, dimensions).
    pub fn validate(&self) -> Result<(), String> {
        let n = self.classes.len();
        if n < 2 {
            return Err(format!("{n} classes"));
        }
        // Names are published in the label table as they are: none cut, merged, past its end,
        // or taken for a name clients print for something else.
        xtiond_client::transport::labels::check_names(&self.classes)?;
        // Names are printed (watch, the page, logs): none empty, none with control characters.
        if let Some(c) = self
            .classes
            .iter()
            .find(|c| c.trim().is_empty() || c.chars().any(char::is_control))
        {
            return Err(format!(
                "class name \"{}\" is empty or has control characters",
                c.escape_debug()
            ));
        }
        match &self.kind {
            ModelKind::Svm(s) => validate_svm(s, n)?,
            ModelKind::Cph(k) => validate_cph(k, n)?,
            ModelKind::Trees(t) => {
                if t.n_classes != n {
                    return Err(format!("forest has {} classes, model {n}", t.n_classes));
                }
                t.validate()?;
            }
            ModelKind::Ensemble(e) => {
                validate_svm(&e.svm, n)?;
                validate_cph(&e.cph, n)?;
                if !(0.0..=1.0).contains(&e.svm_weight) {
                    return Err(format!(
                        "ensemble SVM weight {} outside [0, 1]",
                        e.svm_weight
                    ));
                }
            }
        }
        if let Some(l) = self.leaf {
            if !(l.is_finite() && l > 0.0 && l < 0.1) {
                return Err(format!("voxel leaf {l} m outside (0, 0.1)"));
            }
        }
        if let Some(c) = &self.calibration {
            c.validate()?;
        }
        if let Some(nv) = &self.novelty {
            nv.validate()?;
            if nv.n_classes != n {
                return Err(format!(
                    "novelty calibration: {} classes, model {n}",
                    nv.n_classes
                ));
            }
        }
        Ok(())
    }

    /// Writes the model file.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let err = |msg: String| ModelError::Write {
            path: path.to_path_buf(),
            msg,
        };
        let sha256 = body_hash(self).map_err(|e| err(e.to_string()))?;
        let f = FileOut {
            format: FORMAT,
            version: VERSION,
            sha256,
            model: self,
        };
        let s = serde_json::to_string(&f).map_err(|e| err(e.to_string()))?;
        std::fs::write(path, s).map_err(|e| err(e.to_string()))
    }

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Model, ModelError> {
        let p = || path.to_path_buf();
        // Only a regular file within the size limit: a path may name /dev/zero or a FIFO.
        let text =
            crate::formats::file::read_regular_text(path, crate::formats::file::MAX_MODEL_BYTES)
                .map_err(|source| ModelError::Io { path: p(), source })?;
        Self::from_json(&text, path)
    }

    /// Parses a model file's text (`path` is only used in errors).
    pub fn from_json(text: &str, path: &Path) -> Result<Model, ModelError> {
        let p = || path.to_path_buf();
        let corrupt = |msg: String| ModelError::Corrupt { path: p(), msg };
        // Nothing is built until the text is known to be JSON, a model file's head, and
        // within the parse budget: a hostile file costs little more than its own bytes.
        use crate::formats::json_bounds::{check_syntax, parse_cost, Head};
        let not_json = |e: serde_json::Error| ModelError::NotJson {
            path: p(),
            msg: e.to_string(),
        };
        check_syntax(text).map_err(not_json)?;
        let head = Head::read(text, &["format", "version", "sha256", "model"])
            .map_err(|e| corrupt(e.to_string()))?
            .unwrap_or_default();
        let format = head.str("format").unwrap_or("");
        if format != FORMAT {
            return Err(ModelError::WrongFormat {
                path: p(),
                found: format.to_string(),
            });
        }
        let version = head
            .u64("version")
            .ok_or_else(|| corrupt("missing or non-integer version".into()))?;
        if !(MIN_VERSION as u64..=VERSION as u64).contains(&version) {
            return Err(ModelError::WrongVersion {
                path: p(),
                found: version,
            });
        }
        let stored = head
            .str("sha256")
            .ok_or_else(|| corrupt("missing sha256".into()))?
            .to_string();
        if !head.has("model") {
            return Err(corrupt("missing model".into()));
        }
        let cost = parse_cost(text);
        if cost > MAX_PARSE_BYTES {
            return Err(corrupt(format!(
                "its JSON would take about {} MB to parse (arrays, objects and strings of a few \
                 bytes each), over the limit of {} MB",
                cost >> 20,
                MAX_PARSE_BYTES >> 20
            )));
        }
        #[derive(Deserialize)]
        struct Body {
            model: Model,
        }
        let model = serde_json::from_str::<Body>(text)
            .map_err(|e| corrupt(e.to_string()))?
            .model;
        let computed = body_hash(&model).map_err(|e| corrupt(e.to_string()))?;
        // The checksum covers the body as written. A file written before the feature families
        // had names stores them as letters, which now re-serialise as names: its body's own
        // bytes still carry the stored checksum.
        if computed != stored
            && raw_body(text).map(|b| hex(&Sha256::digest(b))) != Some(stored.clone())
        {
            return Err(ModelError::Checksum {
                path: p(),
                stored,
                computed,
            });
        }
        model.validate().map_err(corrupt)?;
        Ok(model)
    }
}
