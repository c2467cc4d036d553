//! Dataset evaluation: complete every object of a split and tabulate CD-L1, CD-L2 and
//! F-score per category and overall (the paper's Table 1).
//!
//! Metrics are computed in one of two frames ([`EvalFrame`]): the dataset's own (its files'
//! units: metres for gascn's sets, ShapeNet's unit frame for PCN, so PCN numbers compare with
//! published tables) or the model's normalized frame (the validation numbers of training).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::chamfer::{self, Metrics, CD_L1_DISPLAY_SCALE, CD_L2_DISPLAY_SCALE};
use crate::cloud::Point3;
use crate::complete::{Completer, Completion};
use crate::data::{Dataset, Normalization, RawSample};
use crate::error::{Error, Result};

/// The frame the metrics are computed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EvalFrame {
    /// The dataset files' frame and units.
    #[default]
    Dataset,
    /// Each object moved by its partial's [`Normalization`] (bounding-box centre at the
    /// origin, half-diagonal 1), as training's validation.
    Partial,
}

impl std::str::FromStr for EvalFrame {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "dataset" => Ok(EvalFrame::Dataset),
            "partial" => Ok(EvalFrame::Partial),
            _ => Err(Error::invalid(
                "frame",
                format!("unknown frame {s:?}; expected `dataset` or `partial`"),
            )),
        }
    }
}

/// What produces the prediction of each object.
#[derive(Debug, Clone, Copy)]
pub enum Predictor<'a> {
    /// A network.
    Model(&'a Completer),
    /// The trivial baseline: the partial itself, resampled to this many points (seeded).
    Partial(usize),
}

/// Evaluation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// F-score threshold τ, in the frame's units (default 0.01: PCN's F@1 %; 1 cm in metres).
    pub tau: f64,
    /// The metric frame.
    pub frame: EvalFrame,
    /// The partial view of each object to complete (default 0, PCN's test view); objects
    /// without it are listed in [`EvalTable::failures`].
    pub view: usize,
    /// Evaluate at most this many objects (in split order); `None` = all.
    pub limit: Option<usize>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            tau: chamfer::DEFAULT_TAU,
            frame: EvalFrame::Dataset,
            view: 0,
            limit: None,
        }
    }
}

/// Means of the three metrics over a set of objects, raw values in the frame's units.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MetricMeans {
    /// Mean CD-L1.
    pub cd_l1: f64,
    /// Mean CD-L2.
    pub cd_l2: f64,
    /// Mean F-score@τ.
    pub f_score: f64,
    /// Objects averaged.
    pub objects: usize,
}

impl MetricMeans {
    /// Means of `metrics`.
    #[must_use]
    pub fn of<'a>(metrics: impl IntoIterator<Item = &'a Metrics>) -> MetricMeans {
        let mut m = MetricMeans::default();
        for x in metrics {
            m.cd_l1 += x.cd_l1;
            m.cd_l2 += x.cd_l2;
            m.f_score += x.f_score;
            m.objects += 1;
        }
        if m.objects > 0 {
            let k = m.objects as f64;
            m.cd_l1 /= k;
            m.cd_l2 /= k;
            m.f_score /= k;
        }
        m
    }
}

/// One evaluated object, handed to the per-object callback of [`evaluate`].
#[derive(Debug)]
pub struct ObjectEval<'a> {
    /// Index of the object in the split.
    pub index: usize,
    /// The loaded files (dataset frame).
    pub sample: &'a RawSample,
    /// The partial input in the metric frame.
    pub partial: &'a [Point3],
    /// The prediction in the metric frame.
    pub prediction: &'a [Point3],
    /// The ground truth in the metric frame.
    pub truth: &'a [Point3],
    /// The completion with its normals (dataset frame), for a model.
    pub completion: Option<&'a Completion>,
    /// The object's metrics.
    pub metrics: &'a Metrics,
}

/// The result table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalTable {
    /// τ of the F-score.
    pub tau: f64,
    /// The metric frame.
    pub frame: EvalFrame,
    /// Means per category, by category name.
    pub categories: BTreeMap<String, MetricMeans>,
    /// Means over all objects.
    pub overall: MetricMeans,
    /// Unweighted mean of the category means.
    pub category_mean: MetricMeans,
    /// Objects that could not be evaluated: `(category/model, reason)`.
    pub failures: Vec<(String, String)>,
}

impl EvalTable {
    /// Builds the table from per-object `(category, metrics)`.
    #[must_use]
    pub fn from_results(
        results: &[(String, Metrics)],
        tau: f64,
        frame: EvalFrame,
        failures: Vec<(String, String)>,
    ) -> EvalTable {
        let mut by_cat: BTreeMap<String, Vec<&Metrics>> = BTreeMap::new();
        for (c, m) in results {
            by_cat.entry(c.clone()).or_default().push(m);
        }
        let categories: BTreeMap<String, MetricMeans> = by_cat
            .into_iter()
            .map(|(c, ms)| (c, MetricMeans::of(ms)))
            .collect();
        let overall = MetricMeans::of(results.iter().map(|(_, m)| m));
        let n = categories.len().max(1) as f64;
        let category_mean = MetricMeans {
            cd_l1: categories.values().map(|m| m.cd_l1).sum::<f64>() / n,
            cd_l2: categories.values().map(|m| m.cd_l2).sum::<f64>() / n,
            f_score: categories.values().map(|m| m.f_score).sum::<f64>() / n,
            objects: overall.objects,
        };
        EvalTable {
            tau,
            frame,
            categories,
            overall,
            category_mean,
            failures,
        }
    }

    /// The paper's Table 1 layout in Markdown: a row per metric (CD-L1 ×1e3, CD-L2 ×1e4,
    /// F-score@τ), a column per category, then the overall mean (over objects).
    #[must_use]
    pub fn to_markdown(&self) -> String {
        let mut s = String::from("| metric |");
        for c in self.categories.keys() {
            s.push_str(&format!(" {c} |"));
        }
        s.push_str(" overall |\n|---|");
        for _ in 0..=self.categories.len() {
            s.push_str("---:|");
        }
        s.push('\n');
        type Column = fn(&MetricMeans) -> f64;
        let rows: [(&str, Column); 3] = [
            ("CD-L1 ×1e3", |m| m.cd_l1 * CD_L1_DISPLAY_SCALE),
            ("CD-L2 ×1e4", |m| m.cd_l2 * CD_L2_DISPLAY_SCALE),
            ("F-score", |m| m.f_score),
        ];
        for (name, f) in rows {
            let label = if name == "F-score" {
                format!("F-score@{}", self.tau)
            } else {
                name.to_string()
            };
            s.push_str(&format!("| {label} |"));
            for m in self.categories.values() {
                s.push_str(&format!(" {:.3} |", f(m)));
            }
            s.push_str(&format!(" **{:.3}** |\n", f(&self.overall)));
        }
        s
    }
}

/// Evaluates `predictor` on every object of `dataset` (up to `options.limit`), calling
/// `on_object` after each. Objects whose files or completion fail are listed in
/// [`EvalTable::failures`] and left out of the means; the evaluation goes on.
///
/// # Errors
/// [`Error::InvalidArgument`] for a τ that is not positive and finite, or when no object could
/// be evaluated.
pub fn evaluate(
    dataset: &Dataset,
    predictor: Predictor<'_>,
    options: &EvalOptions,
    mut on_object: impl FnMut(&ObjectEval<'_>) -> Result<()>,
) -> Result<EvalTable> {
    if !(options.tau.is_finite() && options.tau > 0.0) {
        return Err(Error::invalid(
            "tau",
            format!("{} is not positive", options.tau),
        ));
    }
    let n = options
        .limit
        .map_or(dataset.len(), |l| l.min(dataset.len()));
    let batch = match predictor {
        Predictor::Model(c) => c.options().batch_size.max(1),
        Predictor::Partial(_) => 16,
    };
    let mut results: Vec<(String, Metrics)> = Vec::with_capacity(n);
    let mut failures = Vec::new();
    let mut start = 0;
    while start < n {
        let end = (start + batch).min(n);
        let mut loaded = Vec::new();
        for i in start..end {
            // An object without the requested view is a listed failure, not a silent
            // substitute view.
            match dataset.load(i, options.view) {
                Ok(s) => loaded.push((i, s)),
                Err(e) => failures.push((object_name(dataset, i), e.to_string())),
            }
        }
        let completions: Vec<Option<Result<Completion>>> = match predictor {
            Predictor::Model(c) => {
                let clouds: Vec<&[Point3]> =
                    loaded.iter().map(|(_, s)| &s.partial.points[..]).collect();
                c.complete_batch(&clouds).into_iter().map(Some).collect()
            }
            Predictor::Partial(_) => loaded.iter().map(|_| None).collect(),
        };
        for ((i, sample), completion) in loaded.iter().zip(completions) {
            let completion = match completion.transpose() {
                Ok(c) => c,
                Err(e) => {
                    failures.push((object_name(dataset, *i), e.to_string()));
                    continue;
                }
            };
            let mut pred = match (&completion, predictor) {
                (Some(c), _) => c.fine.clone(),
                (None, Predictor::Partial(points)) => baseline(&sample.partial.points, points),
                (None, Predictor::Model(_)) => unreachable!("a model gives a completion"),
            };
            let mut truth = sample.complete.points.clone();
            let mut partial = sample.partial.points.clone();
            if options.frame == EvalFrame::Partial {
                let norm = match Normalization::from_partial(&sample.partial.points) {
                    Ok(n) => n,
                    Err(e) => {
                        failures.push((object_name(dataset, *i), e.to_string()));
                        continue;
                    }
                };
                norm.apply_all(&mut pred);
                norm.apply_all(&mut truth);
                norm.apply_all(&mut partial);
            }
            let metrics = match chamfer::metrics(&pred, &truth, options.tau) {
                Ok(m) => m,
                Err(e) => {
                    failures.push((object_name(dataset, *i), e.to_string()));
                    continue;
                }
            };
            on_object(&ObjectEval {
                index: *i,
                sample,
                partial: &partial,
                prediction: &pred,
                truth: &truth,
                completion: completion.as_ref(),
                metrics: &metrics,
            })?;
            results.push((sample.category.clone(), metrics));
        }
        start = end;
    }
    if results.is_empty() {
        return Err(Error::invalid(
            "dataset",
            format!(
                "{}: no object of the {} split could be evaluated{}",
                dataset.root().display(),
                dataset.split(),
                failures
                    .first()
                    .map(|(o, r)| format!(" (first failure: {o}: {r})"))
                    .unwrap_or_default()
            ),
        ));
    }
    Ok(EvalTable::from_results(
        &results,
        options.tau,
        options.frame,
        failures,
    ))
}

fn object_name(dataset: &Dataset, i: usize) -> String {
    let o = &dataset.objects()[i];
    format!("{}/{}", dataset.category_of(i), o.model)
}

/// The partial resampled to `n` points with a fixed seed.
fn baseline(partial: &[Point3], n: usize) -> Vec<Point3> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    crate::data::loader::resample(partial, n, &mut rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(cd_l1: f64, f: f64) -> Metrics {
        Metrics {
            cd_l1,
            cd_l2: cd_l1 * cd_l1,
            f_score: f,
            precision: f,
            recall: f,
            tau: 0.01,
            n_pred: 1,
            n_gt: 1,
        }
    }

    #[test]
    fn table_means_per_category_overall_and_of_categories() {
        let r = vec![
            ("a".to_string(), m(1.0, 0.0)),
            ("a".to_string(), m(3.0, 1.0)),
            ("b".to_string(), m(8.0, 1.0)),
        ];
        let t = EvalTable::from_results(&r, 0.01, EvalFrame::Dataset, vec![]);
        assert_eq!(t.categories["a"].cd_l1, 2.0);
        assert_eq!(t.categories["a"].objects, 2);
        assert_eq!(t.overall.cd_l1, 4.0);
        assert_eq!(t.category_mean.cd_l1, 5.0);
        assert!((t.overall.f_score - 2.0 / 3.0).abs() < 1e-12);
        let md = t.to_markdown();
        assert!(md.starts_with("| metric | a | b | overall |"), "{md}");
        assert!(
            md.contains("| CD-L1 ×1e3 | 2000.000 | 8000.000 | **4000.000** |"),
            "{md}"
        );
    }

    #[test]
    fn frames_parse() {
        assert_eq!("Partial".parse::<EvalFrame>().unwrap(), EvalFrame::Partial);
        assert!("world".parse::<EvalFrame>().is_err());
    }
}
