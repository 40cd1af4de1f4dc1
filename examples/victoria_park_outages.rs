//! Victoria Park without ground truth: how well does odometry + GPS through the EKF hold up when
//! GPS is withheld, and is the filter consistent where GPS is used?
//!
//! ```text
//! cargo run --release --example victoria_park_outages [-- PIPELINE.toml]
//! ```
//!
//! (default pipeline: `examples/pipelines/victoria_park_ekf.toml`.) The pipeline
//! `examples/pipelines/victoria_park_evaluation.toml` reports the same figures as metrics (the
//! `gnss` sensor's `withhold` and the `fix_evaluation` output), for both backends in one run each
//! with outages of every length placed by this rule, which the results page shows.
//!
//! 1. **Baseline run** (every fix offered to the filter): the NIS `rᵀ S⁻¹ r` of every applied GPS
//!    update (2 dof) — its mean against the two-sided 95 % bounds of the mean of `N` χ²₂ values
//!    (normal approximation, `2 ± 1.96·sqrt(4/N)`), and the fraction above `χ²₂(0.95) = 5.99` — and
//!    the fixes the EKF's χ² gate rejected (the logged jumps).
//! 2. **Artificial outages** of 10, 30 and 60 s: the source's `withhold` moves the fixes of each
//!    interval to another channel, so the filter dead-reckons through them on odometry alone;
//!    the position error of the (causal, filtered) estimate at each withheld fix is the error
//!    reported. Outages are placed automatically where GPS is otherwise good: windows starting at
//!    a multiple of 10 s after 60 s, with fixes never more than 2 s apart over the 10 s before
//!    (the filter has converged), at least half the nominal 5 Hz fixes inside (something to
//!    measure), a fix in the last 2 s and at least 5 fixes in the 5 s after; each at least 60 s
//!    after the previous outage's end (recovery); at most 8 per length. The withheld fixes are themselves
//!    GPS: the error includes GPS error (a few metres, see the NIS), so it is an upper bound-ish
//!    figure, not ground truth.

#![allow(clippy::print_stdout)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use estimate::core::{
    BuildContext, Estimator, Measurement, PipelineConfig, Sensor, SensorContext, Source,
    SourceConfig, Stream, Timeline,
};
use estimate::fusion::{Ekf, EkfConfig};
use estimate::manifold::SE2;
use estimate::sensors::gnss::PositionEnu;
use serde_json::Value;

type Error = Box<dyn std::error::Error>;

/// The outcome of one filter run.
struct RunSummary {
    /// (stamp, NIS, dim) of every applied GPS update.
    nis: Vec<(f64, f64, usize)>,
    /// Stamps of the GPS fixes the gate rejected.
    rejected: Vec<f64>,
    /// Position error [m] at each withheld fix: (stamp, error).
    withheld_errors: Vec<(f64, f64)>,
    /// Used fix stamps (for the outage placement).
    fix_stamps: Vec<f64>,
    /// Wall time [s].
    seconds: f64,
    /// Number of states.
    states: usize,
}

fn with_withhold(config: &PipelineConfig, withhold: &[[f64; 2]]) -> Result<PipelineConfig, Error> {
    let mut config = config.clone();
    let source = config
        .source
        .as_ref()
        .ok_or("the pipeline needs one [source] of type victoria_park")?;
    let mut v = serde_json::to_value(source)?;
    if v.get("type").and_then(Value::as_str) != Some("victoria_park") {
        return Err("the pipeline's [source] must be of type victoria_park".into());
    }
    v["withhold"] = serde_json::to_value(withhold)?;
    v["withheld_channel"] = "gps_withheld".into();
    let source: Box<dyn SourceConfig> = serde_json::from_value(v)?;
    config.source = Some(source);
    Ok(config)
}

fn run_filter(config: &PipelineConfig, ctx: &BuildContext) -> Result<RunSummary, Error> {
    let start = std::time::Instant::now();
    let sources: Vec<Box<dyn Source>> = config
        .all_sources()
        .map(|(s, c)| c.build(&ctx.section(s)))
        .collect::<Result<_, _>>()?;
    let mut sensors: Vec<Box<dyn Sensor>> = config
        .sensors
        .iter()
        .enumerate()
        .map(|(i, s)| s.build(&ctx.section(format!("sensors[{i}]"))))
        .collect::<Result<_, _>>()?;
    let ekf_config: EkfConfig = serde_json::from_value({
        let mut v = serde_json::to_value(&config.estimator)?;
        if let Some(o) = v.as_object_mut() {
            o.remove("type");
        }
        v
    })?;
    let mut ekf = Ekf::new(&ekf_config)?;
    let mut timeline = Timeline::new();
    let mut withheld: Vec<Measurement> = Vec::new();
    let mut nis = Vec::new();
    let mut fix_stamps = Vec::new();
    for m in Stream::new(sources, config.stream.order) {
        let m = m?;
        if m.channel == "gps_withheld" {
            withheld.push(m);
            continue;
        }
        let is_gps = m.payload.is::<PositionEnu>();
        for sensor in &mut sensors {
            if !sensor.accepts(&m) {
                continue;
            }
            let output = {
                let mut sctx = SensorContext::new(&mut timeline, ekf.current());
                sensor.process(&m, &mut sctx)?
            };
            let before = ekf.counters().updates;
            ekf.add(m.stamp, output)?;
            if is_gps && ekf.counters().updates > before {
                if let Some(inn) = ekf.last_innovation() {
                    nis.push((inn.stamp, inn.d2, inn.dim));
                }
            }
        }
        if is_gps {
            fix_stamps.push(m.stamp);
        }
    }
    let rejected = ekf
        .rejections()
        .iter()
        .filter(|r| r.factor.contains("gnss"))
        .map(|r| r.stamp)
        .collect();
    let estimate = ekf.finish(&timeline)?;
    let mut withheld_errors = Vec::new();
    for m in &withheld {
        let (Some(key), Some(p)) = (timeline.find(m.stamp), m.payload_as::<PositionEnu>()) else {
            continue;
        };
        let x: &SE2 = estimate.values.get(key)?;
        let e = (x.translation() - p.enu.xy()).norm();
        withheld_errors.push((m.stamp, e));
    }
    Ok(RunSummary {
        nis,
        rejected,
        withheld_errors,
        fix_stamps,
        seconds: start.elapsed().as_secs_f64(),
        states: timeline.len(),
    })
}

/// Outage windows of `length` s where GPS is otherwise good (see the module documentation).
fn place_outages(fixes: &[f64], length: f64, max: usize) -> Vec<[f64; 2]> {
    let Some(&last) = fixes.last() else {
        return Vec::new();
    };
    let count = |a: f64, b: f64| fixes.iter().filter(|t| **t >= a && **t <= b).count() as f64;
    let dense = |a: f64, b: f64| {
        let inside: Vec<f64> = fixes
            .iter()
            .copied()
            .filter(|t| *t >= a && *t <= b)
            .collect();
        inside.len() >= 2
            && inside[0] - a < 2.0
            && b - inside[inside.len() - 1] < 2.0
            && inside.windows(2).all(|w| w[1] - w[0] <= 2.0)
    };
    // Converged before (dense fixes for 10 s), measurable inside (at least half the nominal
    // 5 Hz, fixes in the last 2 s) and GPS back after.
    let good = |t0: f64, t1: f64| {
        dense(t0 - 10.0, t0)
            && count(t0, t1) >= 2.5 * length
            && count(t1 - 2.0, t1) >= 1.0
            && count(t1, t1 + 5.0) >= 5.0
    };
    let mut out = Vec::new();
    let mut t0 = 60.0;
    while t0 + length + 5.0 < last && out.len() < max {
        if good(t0, t0 + length) {
            out.push([t0, t0 + length]);
            t0 += length + 60.0;
            t0 = (t0 / 10.0).ceil() * 10.0;
        } else {
            t0 += 10.0;
        }
    }
    out
}

fn stats(v: &[f64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let rms = (v.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let max = v.iter().copied().fold(0.0, f64::max);
    (mean, rms, max)
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> Result<(), Error> {
    let path = std::env::args().nth(1).map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/pipelines/victoria_park_ekf.toml"),
        PathBuf::from,
    );
    let config = PipelineConfig::load(&path)?;
    let ctx = BuildContext::for_file(&path);

    let base = run_filter(&config, &ctx)?;
    let n = base.nis.len() as f64;
    let nis: Vec<f64> = base.nis.iter().map(|x| x.1).collect();
    let mean_nis = nis.iter().sum::<f64>() / n;
    let dof = base.nis.first().map_or(2, |x| x.2) as f64;
    let half = 1.96 * (2.0 * dof / n).sqrt();
    let above = nis.iter().filter(|d| **d > 5.991).count() as f64 / n;
    println!("# Victoria Park, {}", path.display());
    println!(
        "baseline: {} states, {} GPS updates, {} fixes rejected by the gate, {:.1} s",
        base.states,
        base.nis.len(),
        base.rejected.len(),
        base.seconds
    );
    eprintln!("  rejected fix stamps: {:?}", base.rejected);
    let mut jumps = base.rejected.clone();
    jumps.dedup_by(|a, b| (*a - *b).abs() < 5.0);
    println!(
        "  rejected fixes form {} episodes, starting at t = {:?} s",
        jumps.len(),
        jumps
            .iter()
            .map(|t| (t * 10.0).round() / 10.0)
            .collect::<Vec<_>>()
    );
    println!(
        "  NIS (dof {dof}): mean {mean_nis:.3}, 95% bounds of the mean [{:.3}, {:.3}], \
         median {:.3}, fraction > chi2(0.95) = 5.99: {:.3} (expected 0.05)",
        dof - half,
        dof + half,
        {
            let mut s = nis.clone();
            s.sort_by(f64::total_cmp);
            s[s.len() / 2]
        },
        above
    );
    println!();
    println!("| outage | outages | withheld fixes | mean [m] | RMS [m] | max [m] | run [s] |");
    println!("|---|---|---|---|---|---|---|");
    for length in [10.0, 30.0, 60.0] {
        let windows = place_outages(&base.fix_stamps, length, 8);
        let cfg = with_withhold(&config, &windows)?;
        let run = run_filter(&cfg, &ctx)?;
        let e: Vec<f64> = run.withheld_errors.iter().map(|x| x.1).collect();
        let (mean, rms, max) = stats(&e);
        println!(
            "| {length:.0} s | {} | {} | {mean:.2} | {rms:.2} | {max:.2} | {:.1} |",
            windows.len(),
            e.len(),
            run.seconds
        );
        for w in &windows {
            let e: Vec<f64> = run
                .withheld_errors
                .iter()
                .filter(|x| x.0 >= w[0] && x.0 <= w[1])
                .map(|x| x.1)
                .collect();
            let (mean, rms, max) = stats(&e);
            eprintln!(
                "  {length:.0} s outage [{:.0}, {:.0}] s: {} fixes, mean {mean:.2} m, RMS {rms:.2} m, max {max:.2} m",
                w[0],
                w[1],
                e.len()
            );
        }
    }
    Ok(())
}
