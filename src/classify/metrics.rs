//! The paper's metrics at a probability threshold: Table 2 (TPR = correct / total, FPR =
//! wrong-but-classified / total, unclassified / total), Table 3 (per class) and the confusion
//! matrix, plus the clouds called "unknown object" (models with an unknown hypothesis; on a set
//! of known objects those are misses, like unclassified ones, not false positives). Serialises
//! to the `xtiond eval --json` shape.

use super::{decide_open, Decision, Prediction};

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Name of the confusion matrix's reject column.
pub const UNCLASSIFIED: &str = "unclassified";
/// Name of the confusion matrix's unknown-object column.
pub const UNKNOWN: &str = "unknown";

/// Per-class rates (over that class's samples).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassMetrics {
    pub tpr: f64,
    pub fpr: f64,
    pub unclassified: f64,
    /// Called "unknown object".
    #[serde(default)]
    pub unknown: f64,
    pub n: usize,
}

/// Metrics of one evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub tpr: f64,
    pub fpr: f64,
    pub unclassified: f64,
    /// Called "unknown object".
    #[serde(default)]
    pub unknown: f64,
    /// Accuracy of the top class with no rejection.
    pub accuracy_no_reject: f64,
    pub per_class: BTreeMap<String, ClassMetrics>,
    /// confusion[true][predicted or "unclassified"] = count.
    pub confusion: BTreeMap<String, BTreeMap<String, usize>>,
    pub threshold: f32,
    pub n: usize,
}

impl Metrics {
    /// Metrics of `(true class, prediction)` pairs (classes index `classes`).
    pub fn compute(classes: &[String], results: &[(usize, Prediction)], threshold: f32) -> Metrics {
        let items: Vec<(usize, Decision, usize)> = results
            .iter()
            .map(|(t, p)| (*t, decide_open(p, threshold), p.best))
            .collect();
        Self::from_decisions(classes, &items, threshold)
    }

    /// Metrics of `(true class, decision, top class without rejection)` triples.
    pub fn from_decisions(
        classes: &[String],
        results: &[(usize, Decision, usize)],
        threshold: f32,
    ) -> Metrics {
        let nc = classes.len();
        let mut correct = vec![0usize; nc];
        let mut wrong = vec![0usize; nc];
        let mut rejected = vec![0usize; nc];
        let mut unknown = vec![0usize; nc];
        let mut n = vec![0usize; nc];
        let mut top_ok = 0usize;
        let mut confusion: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
        for &(t, decision, top) in results {
            n[t] += 1;
            if top == t {
                top_ok += 1;
            }
            let row = confusion.entry(classes[t].clone()).or_default();
            match decision {
                Decision::Class(c) if c == t => {
                    correct[t] += 1;
                    *row.entry(classes[c].clone()).or_default() += 1;
                }
                Decision::Class(c) => {
                    wrong[t] += 1;
                    *row.entry(classes[c].clone()).or_default() += 1;
                }
                Decision::Unclassified => {
                    rejected[t] += 1;
                    *row.entry(UNCLASSIFIED.to_string()).or_default() += 1;
                }
                Decision::Unknown => {
                    unknown[t] += 1;
                    *row.entry(UNKNOWN.to_string()).or_default() += 1;
                }
            }
        }
        let total = results.len();
        let rate = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let mut per_class = BTreeMap::new();
        for c in 0..nc {
            if n[c] == 0 {
                continue;
            }
            per_class.insert(
                classes[c].clone(),
                ClassMetrics {
                    tpr: rate(correct[c], n[c]),
                    fpr: rate(wrong[c], n[c]),
                    unclassified: rate(rejected[c], n[c]),
                    unknown: rate(unknown[c], n[c]),
                    n: n[c],
                },
            );
        }
        Metrics {
            tpr: rate(correct.iter().sum(), total),
            fpr: rate(wrong.iter().sum(), total),
            unclassified: rate(rejected.iter().sum(), total),
            unknown: rate(unknown.iter().sum(), total),
            accuracy_no_reject: rate(top_ok, total),
            per_class,
            confusion,
            threshold,
            n: total,
        }
    }

    /// The lowest per-class TPR.
    pub fn min_class_tpr(&self) -> f64 {
        self.per_class
            .values()
            .map(|c| c.tpr)
            .fold(f64::INFINITY, f64::min)
    }

    /// Table 2 row, Table 3 and the confusion matrix as text.
    pub fn render(&self, classes: &[String]) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Table 2 (threshold {:.2}, n = {}): TPR {:.3}  FPR {:.3}  unclassified {:.3}  unknown {:.3}  (accuracy without rejection {:.3})",
            self.threshold, self.n, self.tpr, self.fpr, self.unclassified, self.unknown, self.accuracy_no_reject
        );
        let _ = writeln!(s, "\nTable 3 (per class):");
        let _ = writeln!(
            s,
            "  {:<22} {:>6} {:>6} {:>7} {:>7} {:>4}",
            "class", "TPR", "FPR", "uncl.", "unknown", "n"
        );
        for (name, c) in &self.per_class {
            let _ = writeln!(
                s,
                "  {:<22} {:>6.3} {:>6.3} {:>7.3} {:>7.3} {:>4}",
                name, c.tpr, c.fpr, c.unclassified, c.unknown, c.n
            );
        }
        let _ = writeln!(
            s,
            "\nConfusion matrix (rows: true class, columns: predicted; '-' = unclassified, '?' = unknown):"
        );
        let short: Vec<String> = (0..classes.len()).map(|i| i.to_string()).collect();
        let _ = write!(s, "  {:<22}", "");
        for sh in &short {
            let _ = write!(s, " {:>4}", sh);
        }
        let _ = writeln!(s, " {:>4} {:>4}", "-", "?");
        for name in classes {
            let Some(row) = self.confusion.get(name) else {
                continue;
            };
            let idx = classes.iter().position(|c| c == name).unwrap_or(0);
            let _ = write!(s, "  {:<22}", format!("{idx:>2} {name}"));
            for col in classes {
                let v = row.get(col).copied().unwrap_or(0);
                let _ = write!(s, " {:>4}", if v == 0 { ".".into() } else { v.to_string() });
            }
            let cell = |v: usize| if v == 0 { ".".into() } else { v.to_string() };
            let v = row.get(UNCLASSIFIED).copied().unwrap_or(0);
            let u = row.get(UNKNOWN).copied().unwrap_or(0);
            let _ = writeln!(s, " {:>4} {:>4}", cell(v), cell(u));
        }
        s
    }
}
