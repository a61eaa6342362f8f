//! Evaluating a classifier on a labelled dataset: the per-cloud prediction loop shared by
//! `xtiond eval` and the multi-pass evaluation of the tracker.

use super::dataset::Dataset;
use super::{Classifier, Prediction};

/// Evaluation failures.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("dataset class {0:?} is not one of the model's classes {1:?}")]
    UnknownClass(String, Vec<String>),
    #[error(transparent)]
    Dataset(#[from] super::dataset::DatasetError),
}

/// Maps the dataset's class indices to the model's.
pub fn class_map(model: &Classifier, ds: &Dataset) -> Result<Vec<usize>, EvalError> {
    ds.classes
        .iter()
        .map(|c| {
            model
                .classes()
                .iter()
                .position(|m| m == c)
                .ok_or_else(|| EvalError::UnknownClass(c.clone(), model.classes().to_vec()))
        })
        .collect()
}

/// `(true class index in the model's classes, prediction)` for every cloud of `ds`, each
/// classified with its dataset `up`.
pub fn predict_dataset(
    model: &Classifier,
    ds: &Dataset,
) -> Result<Vec<(usize, Prediction)>, EvalError> {
    let map = class_map(model, ds)?;
    Ok(ds
        .samples
        .iter()
        .map(|s| {
            (
                map[s.label],
                model.predict(&s.points, &s.colors, Some(s.up)),
            )
        })
        .collect())
}

/// Loads `dir` and runs [`predict_dataset`].
pub fn predict_dir(
    model: &Classifier,
    dir: &std::path::Path,
) -> Result<Vec<(usize, Prediction)>, EvalError> {
    let ds = Dataset::load(dir)?;
    predict_dataset(model, &ds)
}
