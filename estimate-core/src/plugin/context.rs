//! The contexts handed to plugins: [`BuildContext`] when a config builds its runtime object, and
//! [`SensorContext`] when a sensor or motion model turns a measurement into factors.

use std::path::{Path, PathBuf};

use crate::{ConfigError, Key, Timeline, Values, WithheldPosition};

/// Where a config came from, for resolving relative paths and naming the file in errors.
///
/// # Example
/// ```
/// use std::path::Path;
/// use estimate_core::BuildContext;
/// let ctx = BuildContext::for_file("runs/pipeline.toml").section("sources[0]");
/// assert_eq!(ctx.resolve("logs/a.csv"), Path::new("runs/logs/a.csv"));
/// assert_eq!(ctx.resolve("/abs/b.csv"), Path::new("/abs/b.csv"));
/// let err = ctx.invalid("path", "an existing file");
/// assert!(err.to_string().contains("sources[0].path"));
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BuildContext {
    /// The directory relative paths in the config resolve against (the config file's directory;
    /// the working directory for a config given as a string).
    pub config_dir: PathBuf,
    /// The config file (or a label like `"<embedded>"`), for messages.
    pub config_file: PathBuf,
    /// The config section being built (`"sensors[1]"`), prefixed to field names in errors.
    pub section: String,
    /// The seed of this run: simulated sources and samplers derive their random streams from
    /// it, so a run is reproducible bit for bit and Monte Carlo runs differ only by seed.
    pub seed: u64,
}

impl Default for BuildContext {
    fn default() -> Self {
        Self {
            config_dir: PathBuf::from("."),
            config_file: PathBuf::from("<config>"),
            section: String::new(),
            seed: 0,
        }
    }
}

impl BuildContext {
    /// The context for a config read from `file`: paths resolve against its directory.
    #[must_use]
    pub fn for_file(file: impl Into<PathBuf>) -> Self {
        let config_file = file.into();
        let config_dir = config_file
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        Self {
            config_dir,
            config_file,
            section: String::new(),
            seed: 0,
        }
    }

    /// A context for a config that is not a file (`origin` names it in messages), resolving
    /// paths against `dir`.
    #[must_use]
    pub fn in_dir(dir: impl Into<PathBuf>, origin: impl Into<PathBuf>) -> Self {
        Self {
            config_dir: dir.into(),
            config_file: origin.into(),
            section: String::new(),
            seed: 0,
        }
    }

    /// This context with the run seed `seed` (see [`seed`](Self::seed)).
    #[must_use]
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// This context for the config section `section` (`"sensors[1]"`).
    #[must_use]
    pub fn section(&self, section: impl Into<String>) -> Self {
        Self {
            section: section.into(),
            ..self.clone()
        }
    }

    /// `path` resolved against [`config_dir`](Self::config_dir) (absolute paths unchanged).
    #[must_use]
    pub fn resolve(&self, path: impl AsRef<Path>) -> PathBuf {
        let path = path.as_ref();
        if path.is_absolute() {
            path.to_path_buf()
        } else {
            self.config_dir.join(path)
        }
    }

    /// The full key path of `field` in this section (`"sensors[1].sigma"`).
    #[must_use]
    pub fn field_path(&self, field: &str) -> String {
        match (self.section.is_empty(), field.is_empty()) {
            (true, _) => field.to_owned(),
            (false, true) => self.section.clone(),
            (false, false) => format!("{}.{field}", self.section),
        }
    }

    /// A [`ConfigError::Invalid`] for `field` of this section: "expected `expected`".
    #[must_use]
    pub fn invalid(&self, field: &str, expected: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            file: self.config_file.display().to_string(),
            field: self.field_path(field),
            expected: expected.into(),
        }
    }
}

/// What a sensor sees while processing a measurement: the run's [`Timeline`] (to find or create
/// the state at a stamp and the named variables) and the estimator's current [`Values`].
///
/// The states a sensor creates are recorded, so the runner can link each new state to its
/// predecessor with the [`MotionModel`](crate::MotionModel), if there is one.
#[derive(Debug)]
pub struct SensorContext<'a> {
    timeline: &'a mut Timeline,
    current: &'a Values,
    created: Vec<(f64, Key)>,
    withheld: Vec<WithheldPosition>,
}

impl<'a> SensorContext<'a> {
    /// A context over a timeline and the current estimate.
    pub fn new(timeline: &'a mut Timeline, current: &'a Values) -> Self {
        Self {
            timeline,
            current,
            created: Vec::new(),
            withheld: Vec::new(),
        }
    }

    /// The state variable at `stamp`, created if new.
    ///
    /// Measurements reach sensors in stamp order, so `stamp` is normally the newest; a sensor
    /// asking for a stamp older than the newest state (and matching none within
    /// [`Timeline::TOLERANCE`]) gets a state inserted in the past through
    /// [`Timeline::insert_past`], with the caveats documented there.
    pub fn state_at(&mut self, stamp: f64) -> Key {
        if let Some(key) = self.timeline.find(stamp) {
            return key;
        }
        let key = match self.timeline.state_at(stamp) {
            Ok(key) => key,
            Err(_) => self.timeline.insert_past(stamp),
        };
        self.created.push((stamp, key));
        key
    }

    /// The newest state, if any.
    #[must_use]
    pub fn latest_state(&self) -> Option<(f64, Key)> {
        self.timeline.latest()
    }

    /// The state just before `stamp` (strictly older), if any.
    #[must_use]
    pub fn state_before(&self, stamp: f64) -> Option<(f64, Key)> {
        self.timeline.before(stamp)
    }

    /// The key of the named variable `name` (a bias, a lever arm, a landmark), stable for the run.
    pub fn named(&mut self, name: &str) -> Key {
        self.timeline.named(name)
    }

    /// The estimator's current estimate (to predict from the previous state).
    #[must_use]
    pub fn current(&self) -> &Values {
        self.current
    }

    /// The timeline, read-only.
    #[must_use]
    pub fn timeline(&self) -> &Timeline {
        self.timeline
    }

    /// The states created through this context, in creation order.
    #[must_use]
    pub fn created(&self) -> &[(f64, Key)] {
        &self.created
    }

    /// Consumes the context, returning the states it created.
    #[must_use]
    pub fn into_created(self) -> Vec<(f64, Key)> {
        self.created
    }

    /// Records a measurement the sensor withheld from the estimator for evaluation (the runner
    /// hands them to the outputs in [`RunResult::withheld`](crate::RunResult::withheld)).
    pub fn withhold(&mut self, position: WithheldPosition) {
        self.withheld.push(position);
    }

    /// Consumes the context, returning the states it created and the withheld measurements.
    #[must_use]
    pub fn into_parts(self) -> (Vec<(f64, Key)>, Vec<WithheldPosition>) {
        (self.created, self.withheld)
    }
}
