//! Time per step of the fixed-lag smoother over a long run: a planar robot with odometry at
//! every step and a pose fix every tenth, a window of 20 states, 10⁵ steps. Prints the mean
//! time per step of the first 10³ steps and of every block of 10⁴ steps (so the start and the
//! end of the run can be compared block by block), and the log-log slope between the first
//! and the last block (0 when the cost per step does not grow with the run). Besides the wall
//! time of `step()`, each block reports the process's CPU time per step (user + system, from
//! `/proc/self/stat` on Linux, in clock ticks of 10 ms: exact enough over 10⁴ steps), which a
//! machine loaded by other work inflates far less than the wall time, and the mean number of
//! Levenberg-Marquardt iterations per step. Each new state is initialised from the smoother's
//! estimate of the previous state composed with the odometry, as a front-end would.
//!
//! `cargo run --release -p estimate-graph --example fixed_lag_flat [-- STEPS]`

use std::time::Instant;

use estimate_core::{Diagonal, Key, PriorResidual, SensorOutput, UnaryFactor};
use estimate_graph::{BetweenSE2, FixedLagParams, FixedLagSmoother, Lag};
use estimate_manifold::{Erased, LieGroup, SE2};
use nalgebra::{DMatrix, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// The process's CPU time (user + system) in seconds, where `/proc/self/stat` exists.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // fields after the parenthesised command name; utime and stime are fields 14 and 15
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every mainstream Linux configuration
    Some(ticks / 100.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 100_000,
    };
    let mut rng = StdRng::seed_from_u64(1);
    let sigma = [0.02, 0.02, 0.01];
    let info = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        3,
        sigma.iter().map(|s| 1.0 / (s * s)),
    ));
    let fix_sigma = [0.5, 0.5, 0.05];
    let mut smoother = FixedLagSmoother::new(FixedLagParams {
        lag: Lag::States(20),
        ..Default::default()
    })?;
    let x = |i: usize| Key::new('x', i as u64);
    let mut truth = SE2::identity();
    smoother.add(
        0.0,
        SensorOutput::new().with_initial(x(0), Box::new(Erased(SE2::identity()))),
    )?;
    smoother.fix(x(0));
    // block ends: 10³, then every 10⁴ steps
    let checkpoints: Vec<usize> = std::iter::once(1_000)
        .chain((1..=steps / 10_000).map(|b| b * 10_000))
        .collect();
    let mut block_seconds = 0.0;
    let mut results = Vec::new();
    let mut max_factors = 0;
    let start = Instant::now();
    let mut block_cpu = cpu_seconds();
    let mut block_iterations = 0;
    for k in 1..=steps {
        let u = SE2::exp(&Vector3::new(0.5, 0.0, 0.1 * (k as f64 * 0.01).sin()));
        truth = truth.compose(&u);
        let noise = Vector3::from_fn(|i, _| sigma[i] * rng.sample::<f64, _>(StandardNormal));
        let z = u.compose(&SE2::exp(&noise));
        // predict the new state from the latest estimate of the previous one, as a front-end
        // does (dead reckoning from the start would drift without bound, and the solver's
        // work per step with it)
        let guess = smoother.estimate().get::<SE2, 3>(x(k - 1))?.compose(&z);
        let mut out = SensorOutput::new()
            .with_factor(BetweenSE2::new(x(k - 1), x(k), z, &info)?)
            .with_initial(x(k), Box::new(Erased(guess)));
        if k % 10 == 0 {
            let e = Vector3::from_fn(|i, _| fix_sigma[i] * rng.sample::<f64, _>(StandardNormal));
            let fix = truth.compose(&SE2::exp(&e));
            out = out.with_factor(UnaryFactor::<PriorResidual<SE2, 3>, 3, 3>::new(
                PriorResidual::new(fix),
                x(k),
                Box::new(Diagonal::from_sigmas(&fix_sigma)?),
            )?);
        }
        smoother.add(k as f64 * 0.1, out)?;
        let report = smoother.step()?;
        max_factors = max_factors.max(smoother.graph().factors.len());
        let index = checkpoints.partition_point(|&c| c < k);
        let checkpoint = steps.min(checkpoints.get(index).copied().unwrap_or(steps));
        let block_start = if index == 0 {
            0
        } else {
            checkpoints[index - 1].min(checkpoint)
        };
        let block = checkpoint - block_start;
        block_seconds += report.seconds;
        block_iterations += report.optimize.as_ref().map_or(0, |r| r.iterations);
        if k == checkpoint {
            let newest = smoother.newest().ok_or("empty window")?.1;
            let est = smoother.estimate().get::<SE2, 3>(newest)?;
            let err = (est.translation() - truth.translation()).norm();
            let cpu = cpu_seconds();
            let cpu_per_step = block_cpu.zip(cpu).map(|(a, b)| (b - a) / block as f64);
            results.push((k, block_seconds / block as f64, cpu_per_step));
            let cpu_text = cpu_per_step.map_or_else(String::new, |c| {
                format!(", CPU {:8.1} µs per step", 1e6 * c)
            });
            block_cpu = cpu;
            println!(
                "steps {:>6}..{k:<6}: {:8.1} µs per step (mean of {block} steps){cpu_text}, \
                 {:.2} LM iterations per step, newest-state position error {err:.3} m, {} factors \
                 in the window",
                block_start + 1,
                1e6 * block_seconds / block as f64,
                block_iterations as f64 / block as f64,
                smoother.graph().factors.len()
            );
            block_iterations = 0;
            block_seconds = 0.0;
        }
    }
    if let (Some(first), Some(last)) = (results.first(), results.last()) {
        if last.0 > first.0 {
            let span = (last.0 as f64 / first.0 as f64).ln();
            let slope = (last.1 / first.1).ln() / span;
            let cpu_slope = match (first.2, last.2) {
                (Some(a), Some(b)) if a > 0.0 => format!(", CPU time {:+.3}", (b / a).ln() / span),
                _ => String::new(),
            };
            println!(
                "log-log slope of time per step from {} to {} steps: wall time {slope:+.3}\
                 {cpu_slope} (0 = flat, 1 = linear growth); at most {max_factors} factors in the \
                 window; total {:.1} s",
                first.0,
                last.0,
                start.elapsed().as_secs_f64()
            );
        }
    }
    Ok(())
}
