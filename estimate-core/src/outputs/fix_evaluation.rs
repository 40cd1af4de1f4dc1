//! The `fix_evaluation` output: how an estimate fares at its position fixes when there is no
//! ground truth (a real GNSS log).
//!
//! - **Withheld fixes** ([`RunResult::withheld`], e.g. the `gnss` sensor's `withhold`
//!   intervals, artificial outages): the error between each withheld fix and the estimated
//!   antenna position `t + R·l` of the state nearest its stamp (within `max_time_diff`; a
//!   filter's states are its causal, filtered estimates), horizontal for a planar fix. Reported
//!   overall (`fixes`, `rms`, `mean`, `max`, `unmatched`), per outage length (`by_length.<L>s`:
//!   `outages`, `fixes`, `rms`, `mean`, `max` over every fix of the outages of that length) and
//!   per outage (`outages`, an array: `t0`, `t1`, `fixes`, `rms`, `max`).
//! - **NIS of the fixes used**: the estimator's `nis` metric (factor name → `n`, `mean`,
//!   `mean_bounds`, `fraction_inside`, as the `ekf` and `correlated_fusion` estimators report
//!   it) with the two-sided 95 % bounds of the mean as numbers: `nis.<factor>.{n, mean, lower,
//!   upper, fraction_inside}`.
//! - **Gated fixes**: the estimator's `rejected_list` (`stamp`, `factor`, `d2`, and `reason`:
//!   entries with a reason other than `gated` are left out) per factor name: `gated.<factor>.{count, episodes, largest_t, largest_d2, first.<i>}` — episodes are
//!   rejections less than 5 s apart counted once, `largest_*` the rejection of the largest
//!   squared Mahalanobis distance, `first.1 …` the first `list_gated` stamps. Stamps are in
//!   seconds since the run's first state (`start`, also reported), so that logs with epoch
//!   stamps stay readable.
//!
//! Every number is a metric of `estimate run --json` and of an experiment (e.g.
//! `fix_evaluation.withheld.by_length.30s.rms`), so `[monte_carlo] metrics` can put them on
//! the results page. A run without withheld fixes, NIS or rejections reports only what it has.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use super::extract::extract_trajectory;
use crate::{
    BuildContext, ConfigError, Output, OutputConfig, OutputReport, RunResult, WithheldPosition,
    WriteError, submit_plugin, write_atomic,
};

/// Config of the `fix_evaluation` output.
///
/// ```toml
/// [[outputs]]
/// type = "fix_evaluation"
/// path = "out/fixes.json"   # optional: without it the metrics are only reported
/// max_time_diff = 0.25      # s, between a withheld fix and the state it is compared with
/// list_gated = 3            # how many gated stamps to report per factor
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixEvaluationOutput {
    /// The JSON file to write, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// The largest stamp difference [s] between a withheld fix and the state it is compared
    /// with; fixes with no state that near are counted as `unmatched`.
    #[serde(default = "default_max_time_diff")]
    pub max_time_diff: f64,
    /// How many stamps of gated fixes (the first ones) to report per factor name.
    #[serde(default = "default_list_gated")]
    pub list_gated: usize,
}

fn default_max_time_diff() -> f64 {
    0.25
}

fn default_list_gated() -> usize {
    3
}

/// Rejections closer than this [s] form one episode (a logged jump spans several fixes).
const EPISODE_GAP: f64 = 5.0;

#[derive(Debug, Clone)]
struct FixEvaluationWriter {
    path: Option<PathBuf>,
    max_time_diff: f64,
    list_gated: usize,
}

#[typetag::serde(name = "fix_evaluation")]
impl OutputConfig for FixEvaluationOutput {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Output>, ConfigError> {
        super::check_max_time_diff(ctx, self.max_time_diff)?;
        Ok(Box::new(FixEvaluationWriter {
            path: self.path.as_ref().map(|p| ctx.resolve(p)),
            max_time_diff: self.max_time_diff,
            list_gated: self.list_gated,
        }))
    }
    fn clone_box(&self) -> Box<dyn OutputConfig> {
        Box::new(self.clone())
    }
}

/// Count, RMS, mean and maximum of errors.
#[derive(Debug, Clone, Copy, Default)]
struct Errors {
    n: usize,
    sum: f64,
    sq: f64,
    max: f64,
}

impl Errors {
    fn add(&mut self, e: f64) {
        self.n += 1;
        self.sum += e;
        self.sq += e * e;
        self.max = self.max.max(e);
    }
    fn rms(&self) -> f64 {
        (self.sq / self.n as f64).sqrt()
    }
    fn json(&self) -> Map<String, Value> {
        let mut m = Map::new();
        m.insert("fixes".into(), self.n.into());
        if self.n > 0 {
            m.insert("rms".into(), json!(self.rms()));
            m.insert("mean".into(), json!(self.sum / self.n as f64));
            m.insert("max".into(), json!(self.max));
        }
        m
    }
}

/// The `by_length` key of an outage `[t0, t1]`: its length in seconds (`"30s"`, `"2.5s"`).
fn length_key(interval: [f64; 2]) -> String {
    let l = ((interval[1] - interval[0]) * 10.0).round() / 10.0;
    if l.fract() == 0.0 {
        format!("{l:.0}s")
    } else {
        format!("{l:.1}s")
    }
}

/// The error of each withheld fix against the estimate (`None`: no state within `max_dt`).
fn withheld_errors(
    result: &RunResult,
    max_dt: f64,
) -> Result<Vec<(&WithheldPosition, Option<f64>)>, WriteError> {
    if result.withheld.is_empty() {
        return Ok(Vec::new());
    }
    let trajectory = extract_trajectory(result)?.trajectory;
    let stamps = &trajectory.stamps;
    Ok(result
        .withheld
        .iter()
        .map(|w| {
            // The state nearest the fix's stamp.
            let i = stamps.partition_point(|t| *t < w.stamp);
            let nearest = [i.checked_sub(1), (i < stamps.len()).then_some(i)]
                .into_iter()
                .flatten()
                .min_by(|a, b| {
                    (stamps[*a] - w.stamp)
                        .abs()
                        .total_cmp(&(stamps[*b] - w.stamp).abs())
                })
                .filter(|j| (stamps[*j] - w.stamp).abs() <= max_dt);
            let error = nearest.map(|j| {
                let pose = &trajectory.poses[j];
                let antenna = pose.translation() + pose.rotation().matrix() * w.lever_arm;
                let d = antenna - w.position;
                if w.horizontal {
                    d.xy().norm()
                } else {
                    d.norm()
                }
            });
            (w, error)
        })
        .collect())
}

/// The `withheld` section (module documentation).
fn withheld_section(errors: &[(&WithheldPosition, Option<f64>)]) -> Map<String, Value> {
    let mut all = Errors::default();
    let mut unmatched = 0usize;
    // Outages in first-seen order, with their errors.
    let mut outages: Vec<([f64; 2], Errors)> = Vec::new();
    for (w, e) in errors {
        let Some(e) = *e else {
            unmatched += 1;
            continue;
        };
        all.add(e);
        match outages.iter_mut().find(|(i, _)| *i == w.interval) {
            Some((_, o)) => o.add(e),
            None => {
                let mut o = Errors::default();
                o.add(e);
                outages.push((w.interval, o));
            }
        }
    }
    let mut out = all.json();
    out.insert("unmatched".into(), unmatched.into());
    let mut by_length: Vec<(f64, String, usize, Errors)> = Vec::new();
    for (interval, o) in &outages {
        let key = length_key(*interval);
        let i = match by_length.iter().position(|b| b.1 == key) {
            Some(i) => i,
            None => {
                by_length.push((interval[1] - interval[0], key, 0, Errors::default()));
                by_length.len() - 1
            }
        };
        let e = &mut by_length[i];
        e.2 += 1;
        e.3.n += o.n;
        e.3.sum += o.sum;
        e.3.sq += o.sq;
        e.3.max = e.3.max.max(o.max);
    }
    by_length.sort_by(|a, b| a.0.total_cmp(&b.0));
    let by_length: Map<String, Value> = by_length
        .into_iter()
        .map(|(_, key, count, e)| {
            let mut m = e.json();
            m.insert("outages".into(), count.into());
            (key, Value::Object(m))
        })
        .collect();
    out.insert("by_length".into(), Value::Object(by_length));
    let outages: Vec<Value> = outages
        .iter()
        .map(|(interval, o)| {
            let mut m = Map::new();
            m.insert("t0".into(), json!(interval[0]));
            m.insert("t1".into(), json!(interval[1]));
            m.extend(o.json());
            Value::Object(m)
        })
        .collect();
    out.insert("outages".into(), Value::Array(outages));
    out
}

/// The `nis` section: the estimator's `nis` metric with the bounds of the mean as numbers.
fn nis_section(nis: &Map<String, Value>) -> Map<String, Value> {
    nis.iter()
        .map(|(factor, s)| {
            let mut m = Map::new();
            for k in ["n", "mean", "fraction_inside"] {
                if let Some(v) = s.get(k) {
                    m.insert(k.into(), v.clone());
                }
            }
            if let Some([lo, hi]) = s
                .get("mean_bounds")
                .and_then(Value::as_array)
                .map(Vec::as_slice)
            {
                m.insert("lower".into(), lo.clone());
                m.insert("upper".into(), hi.clone());
            }
            (factor.clone(), Value::Object(m))
        })
        .collect()
}

/// The `gated` section from the estimator's `rejected_list`, stamps since `start`; every factor
/// of `used` (the names with a NIS) is reported, with a count of 0 if none was gated.
fn gated_section(
    rejected: &[Value],
    used: &[String],
    start: f64,
    list: usize,
) -> Map<String, Value> {
    let mut factors: Vec<(String, Vec<(f64, f64)>)> =
        used.iter().map(|f| (f.clone(), Vec::new())).collect();
    for r in rejected {
        let (Some(stamp), Some(factor)) = (
            r.get("stamp").and_then(Value::as_f64),
            r.get("factor").and_then(Value::as_str),
        ) else {
            continue;
        };
        // Only the gate's rejections (the EKF also lists factors it could not apply).
        if r.get("reason")
            .and_then(Value::as_str)
            .is_some_and(|reason| reason != "gated")
        {
            continue;
        }
        let d2 = r.get("d2").and_then(Value::as_f64).unwrap_or(f64::NAN);
        match factors.iter_mut().find(|(f, _)| f == factor) {
            Some((_, v)) => v.push((stamp - start, d2)),
            None => factors.push((factor.to_owned(), vec![(stamp - start, d2)])),
        }
    }
    factors
        .into_iter()
        .map(|(factor, mut v)| {
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            let episodes = if v.is_empty() {
                0
            } else {
                1 + v
                    .windows(2)
                    .filter(|w| w[1].0 - w[0].0 >= EPISODE_GAP)
                    .count()
            };
            let mut m = Map::new();
            m.insert("count".into(), v.len().into());
            m.insert("episodes".into(), episodes.into());
            if let Some(&(t, d2)) = v
                .iter()
                .filter(|x| x.1.is_finite())
                .max_by(|a, b| a.1.total_cmp(&b.1))
            {
                m.insert("largest_t".into(), json!(t));
                m.insert("largest_d2".into(), json!(d2));
            }
            let first: Map<String, Value> = v
                .iter()
                .take(list)
                .enumerate()
                .map(|(i, x)| ((i + 1).to_string(), json!(x.0)))
                .collect();
            m.insert("first".into(), Value::Object(first));
            (factor, Value::Object(m))
        })
        .collect()
}

/// The `fix_evaluation` metrics of a run (see the module documentation).
///
/// # Errors
/// [`WriteError::Missing`] when there are withheld fixes but no pose to compare them with.
///
/// # Example
/// ```
/// use estimate_core::outputs::fix_evaluation;
/// use estimate_core::{RunResult, WithheldPosition};
/// use estimate_manifold::SE2;
/// use nalgebra::Vector3;
///
/// let mut result = RunResult::default();
/// for (t, x) in [(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)] {
///     let key = result.timeline.state_at(t).unwrap();
///     result.estimate.values.insert(key, SE2::new(x, 0.0, 0.0));
/// }
/// // Two fixes withheld over [0.5, 2.5] s: 3 m and 4 m off.
/// for (t, y) in [(1.0, 3.0), (2.05, 4.0)] {
///     result.withheld.push(WithheldPosition {
///         sensor: "gps".into(),
///         stamp: t,
///         position: Vector3::new(t.round(), y, 0.0),
///         lever_arm: Vector3::zeros(),
///         horizontal: true,
///         interval: [0.5, 2.5],
///     });
/// }
/// let m = fix_evaluation(&result, 0.25, 3).unwrap();
/// let outage = &m["withheld"]["by_length"]["2s"];
/// assert_eq!(outage["fixes"], 2);
/// assert!((outage["rms"].as_f64().unwrap() - 12.5f64.sqrt()).abs() < 1e-12);
/// assert_eq!(outage["max"], 4.0);
/// ```
pub fn fix_evaluation(
    result: &RunResult,
    max_time_diff: f64,
    list_gated: usize,
) -> Result<Map<String, Value>, WriteError> {
    let mut out = Map::new();
    let start = result.timeline.states().next().map_or(0.0, |(t, _)| t);
    out.insert("start".into(), json!(start));
    let errors = withheld_errors(result, max_time_diff)?;
    if !errors.is_empty() {
        out.insert("withheld".into(), Value::Object(withheld_section(&errors)));
    }
    let metrics = &result.estimate.metrics;
    let mut used = Vec::new();
    if let Some(nis) = metrics.get("nis").and_then(Value::as_object) {
        out.insert("nis".into(), Value::Object(nis_section(nis)));
        used = nis.keys().cloned().collect();
    }
    if let Some(rejected) = metrics.get("rejected_list").and_then(Value::as_array) {
        out.insert(
            "gated".into(),
            Value::Object(gated_section(rejected, &used, start, list_gated)),
        );
    }
    Ok(out)
}

impl Output for FixEvaluationWriter {
    fn write(&self, result: &RunResult) -> Result<OutputReport, WriteError> {
        let metrics = fix_evaluation(result, self.max_time_diff, self.list_gated)?;
        if let Some(path) = &self.path {
            let text = serde_json::to_string_pretty(&metrics)
                .map_err(|e| WriteError::Failed(format!("fix evaluation to JSON: {e}")))?;
            write_atomic(path, |w| writeln!(w, "{text}"))?;
        }
        Ok(OutputReport {
            path: self.path.clone(),
            metrics,
        })
    }
}

submit_plugin!(
    output,
    FixEvaluationOutput,
    "Evaluation without ground truth: error at withheld fixes per outage length, NIS of the used ones, gated ones",
    example = FixEvaluationOutput {
        path: Some("out/fixes.json".into()),
        max_time_diff: 0.25,
        list_gated: 3,
    }
);

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn gated_fixes_form_episodes_with_the_largest_distance() {
        let mut rejected: Vec<Value> = [(110.0, 20.0), (111.0, 90.0), (130.0, 15.0)]
            .iter()
            .map(|(t, d2)| json!({ "stamp": t, "factor": "gnss_position", "d2": d2 }))
            .collect();
        rejected.push(json!({ "stamp": 140.0, "factor": "gnss_position", "reason": "past_state" }));
        let g = gated_section(&rejected, &["heading".to_owned()], 100.0, 2);
        assert_eq!(g["heading"]["count"], 0);
        assert_eq!(g["heading"]["episodes"], 0);
        let g = &g["gnss_position"];
        assert_eq!(g["count"], 3);
        assert_eq!(g["episodes"], 2);
        assert_eq!(g["largest_t"], 11.0);
        assert_eq!(g["largest_d2"], 90.0);
        assert_eq!(g["first"], json!({ "1": 10.0, "2": 11.0 }));
    }

    #[test]
    fn nis_bounds_become_numbers() {
        let nis = json!({ "gnss_position": { "n": 10, "mean": 1.9, "mean_bounds": [1.2, 2.9],
            "fraction_inside": 0.9, "dim": 2 } });
        let s = nis_section(nis.as_object().unwrap());
        assert_eq!(s["gnss_position"]["lower"], 1.2);
        assert_eq!(s["gnss_position"]["upper"], 2.9);
        assert!(s["gnss_position"].get("dim").is_none());
    }

    #[test]
    fn unmatched_fixes_and_bad_settings() {
        let mut result = RunResult::default();
        let key = result.timeline.state_at(0.0).unwrap();
        result
            .estimate
            .values
            .insert(key, estimate_manifold::SE2::new(0.0, 0.0, 0.0));
        result.withheld.push(WithheldPosition {
            sensor: "gps".into(),
            stamp: 1.0,
            position: nalgebra::Vector3::zeros(),
            lever_arm: nalgebra::Vector3::zeros(),
            horizontal: true,
            interval: [0.0, 10.0],
        });
        let m = fix_evaluation(&result, 0.25, 3).unwrap();
        assert_eq!(m["withheld"]["unmatched"], 1);
        assert_eq!(m["withheld"]["fixes"], 0);
        let bad = FixEvaluationOutput {
            path: None,
            max_time_diff: -1.0,
            list_gated: 3,
        };
        let err = bad
            .build(&BuildContext::default().section("outputs[0]"))
            .err()
            .unwrap();
        assert!(
            err.to_string().contains("outputs[0].max_time_diff"),
            "{err}"
        );
    }
}
