//! The pipeline [`Runner`]: builds every plugin through its config's `build`, streams the
//! sources' measurements in stamp order through the sensors that accept them into the
//! estimator, finishes it and hands the result to every output. It never names a concrete
//! backend: everything is found through the configs' trait objects.

use std::path::Path;
use std::time::Instant;

use crate::{
    BuildContext, ConfigError, ConfigFormat, Estimator, EstimatorError, Measurement, MotionModel,
    Origin, Output, OutputReport, PipelineConfig, RunResult, RunStats, Sensor, SensorContext,
    SensorError, SensorOutput, Source, Stream, StreamError, Timeline, WithheldPosition, WriteError,
};

/// Why a run failed, and which exit code the command-line tool gives it
/// ([`exit_code`](RunError::exit_code): 2 for bad input, 1 for a failed estimation).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// The config is bad (including a plugin's `build` refusing its settings).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The data could not be read or is out of order.
    #[error(transparent)]
    Stream(Box<StreamError>),
    /// A sensor model failed on a measurement.
    #[error("sensor {sensor:?} on the measurement at {origin} (t = {stamp} s): {error}")]
    Sensor {
        /// The sensor's id.
        sensor: String,
        /// Where the measurement came from.
        origin: Origin,
        /// Its stamp.
        stamp: f64,
        /// What went wrong.
        error: Box<SensorError>,
    },
    /// The motion model failed between two states.
    #[error("motion model between t = {from} s and t = {to} s: {error}")]
    Motion {
        /// The earlier stamp.
        from: f64,
        /// The later stamp.
        to: f64,
        /// What went wrong.
        error: Box<SensorError>,
    },
    /// The estimator failed.
    #[error("estimator {estimator:?} failed {stage}: {error}")]
    Estimator {
        /// The estimator's name.
        estimator: String,
        /// "adding the factors at t = … s" or "finishing".
        stage: String,
        /// What went wrong.
        error: Box<EstimatorError>,
    },
    /// An output could not be written.
    #[error("{section}: {error}")]
    Output {
        /// The config section (`outputs[1]`).
        section: String,
        /// What went wrong.
        error: Box<WriteError>,
    },
    /// One run of an [`Experiment`](crate::Experiment) failed on bad input (which stops the
    /// experiment; a failed estimation is recorded and the experiment goes on).
    #[error("variant {variant:?}, seed {seed}: {error}")]
    InRun {
        /// The variant's name.
        variant: String,
        /// The run's seed.
        seed: u64,
        /// What went wrong.
        error: Box<RunError>,
    },
}

impl From<StreamError> for RunError {
    fn from(e: StreamError) -> Self {
        Self::Stream(Box::new(e))
    }
}

impl RunError {
    /// 2 for bad input (config, files, data — the message names the file and line or field), 1
    /// for a failed estimation.
    #[must_use]
    pub fn exit_code(&self) -> i32 {
        let input = match self {
            Self::Config(_) | Self::Stream(_) => true,
            Self::Sensor { error, .. } | Self::Motion { error, .. } => error.is_input_error(),
            Self::Estimator { error, .. } => error.is_input_error(),
            Self::Output { error, .. } => error.is_input_error(),
            Self::InRun { error, .. } => return error.exit_code(),
        };
        if input { 2 } else { 1 }
    }
}

/// What a run produced: the result the outputs saw, and each output's report (in config order).
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The estimate, timeline and statistics.
    pub result: RunResult,
    /// One report per `[[outputs]]` table, in order.
    pub reports: Vec<OutputReport>,
}

/// A progress notification from a running pipeline (for a progress bar; sources do not know
/// their length, so it reports counts and stamps, not fractions).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Progress {
    /// Everything was built; measurements start flowing.
    Started {
        /// The number of sources.
        sources: usize,
    },
    /// A measurement was processed (sent every measurement; throttle in the callback).
    Measurement {
        /// How many so far.
        count: usize,
        /// Its stamp.
        stamp: f64,
    },
    /// All measurements are in; the estimator is finishing (a batch solve may take a while).
    Finishing,
    /// The outputs are being written.
    Writing,
}

/// Runs a [`PipelineConfig`], optionally reporting [`Progress`].
///
/// # Example
/// ```no_run
/// use estimate_core::{Progress, Runner};
/// let outcome = Runner::from_file("pipeline.toml")?
///     .on_progress(|p| if let Progress::Finishing = p { eprintln!("solving…") })
///     .run()?;
/// println!("{} states", outcome.result.timeline.len());
/// # Ok::<(), estimate_core::RunError>(())
/// ```
pub struct Runner<'a> {
    config: PipelineConfig,
    ctx: BuildContext,
    progress: Option<Box<dyn FnMut(Progress) + 'a>>,
}

impl core::fmt::Debug for Runner<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Runner")
            .field("config", &self.config)
            .field("ctx", &self.ctx)
            .finish_non_exhaustive()
    }
}

impl<'a> Runner<'a> {
    /// A runner for `config`; `ctx` resolves its relative paths.
    #[must_use]
    pub fn new(config: PipelineConfig, ctx: BuildContext) -> Self {
        Self {
            config,
            ctx,
            progress: None,
        }
    }

    /// Loads the pipeline file at `path`; its paths resolve against the file's directory.
    ///
    /// # Errors
    /// [`RunError::Config`].
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, RunError> {
        let path = path.as_ref();
        let config = PipelineConfig::load(path)?;
        Ok(Self::new(config, BuildContext::for_file(path)))
    }

    /// Parses a pipeline from `text`; `ctx` names it and resolves its paths.
    ///
    /// # Errors
    /// [`RunError::Config`].
    pub fn from_str(text: &str, format: ConfigFormat, ctx: BuildContext) -> Result<Self, RunError> {
        let origin = ctx.config_file.display().to_string();
        let config = PipelineConfig::from_str(text, format, &origin)?;
        Ok(Self::new(config, ctx))
    }

    /// Calls `f` with each [`Progress`] event.
    #[must_use]
    pub fn on_progress(mut self, f: impl FnMut(Progress) + 'a) -> Self {
        self.progress = Some(Box::new(f));
        self
    }

    /// The config being run.
    #[must_use]
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// Runs the pipeline once, with the seed of the [`BuildContext`] (`[monte_carlo]` and
    /// `[[variants]]` are for [`Experiment`](crate::Experiment), which runs a `Runner` per
    /// variant and seed).
    ///
    /// Everything is built before any data is read, so config errors come first. Measurements
    /// reach the sensors in stamp order; every sensor that [`accepts`](Sensor::accepts) one
    /// processes it. When a sensor creates a state and there is a motion model, the model's
    /// factors from the preceding state are added first, then the sensor's. At the end the
    /// estimator finishes and every output writes; if an output fails the others are still
    /// written and the first failure is returned.
    ///
    /// # Errors
    /// [`RunError`]; see [`RunError::exit_code`].
    pub fn run(mut self) -> Result<RunOutcome, RunError> {
        let start = Instant::now();
        let built = Built::new(&self.config, &self.ctx)?;
        let Built {
            sources,
            mut sensors,
            mut motion,
            mut estimator,
            outputs,
        } = built;
        self.notify(Progress::Started {
            sources: sources.len(),
        });

        let truth = sources.iter().find_map(|source| source.truth());
        let mut timeline = Timeline::new();
        let mut stats = RunStats::default();
        let mut withheld = Vec::new();
        for m in Stream::new(sources, self.config.stream.order) {
            let m = m?;
            stats.measurements += 1;
            *stats.per_channel.entry(m.channel.clone()).or_default() += 1;
            let mut used = false;
            for sensor in &mut sensors {
                if !sensor.accepts(&m) {
                    continue;
                }
                used = true;
                stats.factors += step(
                    sensor.as_mut(),
                    &mut motion,
                    estimator.as_mut(),
                    &mut timeline,
                    &m,
                    &mut withheld,
                )?;
            }
            if !used {
                stats.unused += 1;
            }
            self.notify(Progress::Measurement {
                count: stats.measurements,
                stamp: m.stamp,
            });
        }

        self.notify(Progress::Finishing);
        let estimate = estimator
            .finish(&timeline)
            .map_err(|error| RunError::Estimator {
                estimator: estimator.name().to_owned(),
                stage: "finishing".to_owned(),
                error: Box::new(error),
            })?;
        stats.seconds = start.elapsed().as_secs_f64();

        let reference = self.config.reference.clone().map(|mut r| {
            r.path = self.ctx.resolve(&r.path);
            r
        });
        let result = RunResult {
            estimate,
            timeline,
            reference,
            truth,
            stats,
            withheld,
        };

        self.notify(Progress::Writing);
        let mut reports = Vec::with_capacity(outputs.len());
        let mut first_error = None;
        for (i, output) in outputs.iter().enumerate() {
            match output.write(&result) {
                Ok(report) => reports.push(report),
                Err(error) => {
                    reports.push(OutputReport::default());
                    first_error.get_or_insert(RunError::Output {
                        section: format!("outputs[{i}]"),
                        error: Box::new(error),
                    });
                }
            }
        }
        match first_error {
            Some(e) => Err(e),
            None => Ok(RunOutcome { result, reports }),
        }
    }

    fn notify(&mut self, p: Progress) {
        if let Some(f) = self.progress.as_mut() {
            f(p);
        }
    }
}

/// Runs `config` (its relative paths resolved by `ctx`). See [`Runner::run`].
///
/// # Errors
/// [`RunError`].
pub fn run(config: &PipelineConfig, ctx: &BuildContext) -> Result<RunOutcome, RunError> {
    Runner::new(config.clone(), ctx.clone()).run()
}

/// Parses and runs a pipeline given as text (TOML, YAML or JSON), paths resolving against the
/// working directory.
///
/// # Errors
/// [`RunError`].
pub fn run_str(text: &str, format: ConfigFormat) -> Result<RunOutcome, RunError> {
    Runner::from_str(text, format, BuildContext::in_dir(".", "<string>"))?.run()
}

/// Every runtime object of a pipeline.
struct Built {
    sources: Vec<Box<dyn Source>>,
    sensors: Vec<Box<dyn Sensor>>,
    motion: Option<Box<dyn MotionModel>>,
    estimator: Box<dyn Estimator>,
    outputs: Vec<Box<dyn Output>>,
}

impl Built {
    fn new(config: &PipelineConfig, ctx: &BuildContext) -> Result<Self, ConfigError> {
        config.validate(&ctx.config_file.display().to_string())?;
        let sources = config
            .all_sources()
            .map(|(section, s)| s.build(&ctx.section(section)))
            .collect::<Result<_, _>>()?;
        let sensors = config
            .sensors
            .iter()
            .enumerate()
            .map(|(i, s)| s.build(&ctx.section(format!("sensors[{i}]"))))
            .collect::<Result<_, _>>()?;
        let motion = config
            .motion
            .as_ref()
            .map(|m| m.build(&ctx.section("motion")))
            .transpose()?;
        let estimator = config.estimator.build(&ctx.section("estimator"))?;
        let outputs = config
            .outputs
            .iter()
            .enumerate()
            .map(|(i, o)| o.build(&ctx.section(format!("outputs[{i}]"))))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            sources,
            sensors,
            motion,
            estimator,
            outputs,
        })
    }
}

/// One sensor on one measurement: process, motion factors for the states it created, add; the
/// measurements it withheld go to `withheld`. Returns the number of factors added.
fn step(
    sensor: &mut dyn Sensor,
    motion: &mut Option<Box<dyn MotionModel>>,
    estimator: &mut dyn Estimator,
    timeline: &mut Timeline,
    m: &Measurement,
    withheld: &mut Vec<WithheldPosition>,
) -> Result<usize, RunError> {
    let (output, created) = {
        let mut ctx = SensorContext::new(timeline, estimator.current());
        let output = sensor
            .process(m, &mut ctx)
            .map_err(|error| RunError::Sensor {
                sensor: sensor.id().to_owned(),
                origin: m.origin.clone(),
                stamp: m.stamp,
                error: Box::new(error),
            })?;
        let (created, held) = ctx.into_parts();
        withheld.extend(held);
        (output, created)
    };
    let mut added = 0;
    if let Some(motion) = motion.as_mut() {
        let mut predicted = SensorOutput::new();
        for &(stamp, key) in &created {
            let Some(prev) = timeline.before(stamp) else {
                continue;
            };
            let ctx = SensorContext::new(timeline, estimator.current());
            let out =
                motion
                    .factors(prev, (stamp, key), &ctx)
                    .map_err(|error| RunError::Motion {
                        from: prev.0,
                        to: stamp,
                        error: Box::new(error),
                    })?;
            predicted.extend(out);
        }
        if !predicted.is_empty() {
            added += predicted.factors.len();
            add(estimator, m.stamp, predicted)?;
        }
    }
    added += output.factors.len();
    if !output.is_empty() {
        add(estimator, m.stamp, output)?;
    }
    Ok(added)
}

fn add(estimator: &mut dyn Estimator, stamp: f64, output: SensorOutput) -> Result<(), RunError> {
    estimator
        .add(stamp, output)
        .map_err(|error| RunError::Estimator {
            estimator: estimator.name().to_owned(),
            stage: format!("adding the factors at t = {stamp} s"),
            error: Box::new(error),
        })
}
