//! Per-step and per-episode records, their CSV form, and atomic file writing.
//!
//! Files are written to a temporary `NAME.<host>-<pid>-<n>.tmp` and renamed into place, so a
//! killed run never leaves a half-written result behind; the temporary a killed writer leaves
//! is removed by the next run into the folder ([`remove_dead_writers_temporaries`]).
//! Floating-point fields use Rust's shortest round-trip formatting, so the same run gives
//! byte-identical files. Every CSV file has its header
//! line, also when it has no rows ([`to_csv`]): an empty table is a header alone, never an
//! empty file.

use bait::human::simulated::Overlay;
use bait::human::GroundTruth;
use bait::session::{EpisodeSummary, StepReport};
use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// One row of `steps.csv`: the state at the start of step t, both actions, the ground truth,
/// the robot's estimate, the prediction errors and the planner's diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Controller name.
    pub controller: String,
    /// Trial index.
    pub trial: usize,
    /// Episode index (0-based).
    pub episode: usize,
    /// Step index within the episode (0-based).
    pub step: usize,
    /// Robot x (m).
    pub robot_x: f64,
    /// Robot y (m).
    pub robot_y: f64,
    /// Robot heading (rad).
    pub robot_theta: f64,
    /// Robot speed (m/s).
    pub robot_v: f64,
    /// Human x (m).
    pub human_x: f64,
    /// Human y (m).
    pub human_y: f64,
    /// Human heading (rad).
    pub human_theta: f64,
    /// Human speed (m/s).
    pub human_v: f64,
    /// Robot steering (rad).
    pub robot_steer: f64,
    /// Robot acceleration (m/s²).
    pub robot_accel: f64,
    /// Human action grid index.
    pub human_action: usize,
    /// Human steering (rad).
    pub human_steer: f64,
    /// Human acceleration (m/s²).
    pub human_accel: f64,
    /// Ground-truth belief φ^GT (empty for a human whose latent state is unknown).
    pub phi_gt: Option<f64>,
    /// Ground-truth z^GT, progress weight.
    pub z_gt_progress: Option<f64>,
    /// Ground-truth z^GT, safety weight.
    pub z_gt_safety: Option<f64>,
    /// Overlay of the simulated human's attractor (none, cautious, spike).
    pub overlay: String,
    /// The robot's geometric yield belief b_y after the step.
    pub b_y: f64,
    /// Interaction indicator I_int at the start of the step.
    pub i_int: u8,
    /// Posterior φ̂ after the step.
    pub phi_hat: f64,
    /// Posterior ẑ progress weight after the step.
    pub z_hat_progress: f64,
    /// Posterior ẑ safety weight after the step.
    pub z_hat_safety: f64,
    /// 1-step displacement error of the predicted human position (m); empty at the last step.
    pub ade_1: Option<f64>,
    /// H-step average displacement error (m); empty when fewer than H steps follow.
    pub ade_h: Option<f64>,
    /// H-step final displacement error (m); empty when fewer than H steps follow.
    pub fde_h: Option<f64>,
    /// Influence/trust arbitration β (empty for controllers without one).
    pub beta: Option<f64>,
    /// Planner cost terms of the chosen plan, `name=value` joined by `;` (empty without a planner).
    pub costs: String,
    /// Fraction of rollouts excluded by the CVaR gate (empty without a planner).
    pub gated_fraction: Option<f64>,
}

/// One row of `episodes.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Controller name.
    pub controller: String,
    /// Trial index.
    pub trial: usize,
    /// Episode index (0-based).
    pub episode: usize,
    /// Human lane progress of the episode.
    pub lane_progress: f64,
    /// Merge success.
    pub merged: bool,
    /// The episode ended in a collision.
    pub collision: bool,
    /// Smallest centre distance (m).
    pub min_distance: f64,
    /// φ^GT at the end of the episode.
    pub phi_gt_end: Option<f64>,
    /// φ̂ at the end of the episode.
    pub phi_hat_end: f64,
    /// β in force during the episode (empty for controllers without one).
    pub beta: Option<f64>,
    /// Steps the human spent off the road.
    pub offroad_steps: usize,
    /// Steps played.
    pub steps: usize,
}

fn overlay_name(o: Overlay) -> &'static str {
    match o {
        Overlay::None => "none",
        Overlay::Cautious => "cautious",
        Overlay::Spike => "spike",
    }
}

impl StepRecord {
    /// The row of a step the session reported, with the human's latent state when known;
    /// the prediction errors are left empty (they are known when the episode closes).
    pub fn from_report(
        controller: &str,
        trial: usize,
        r: &StepReport<'_>,
        truth: Option<GroundTruth>,
    ) -> Self {
        let s = &r.from;
        Self {
            controller: controller.to_string(),
            trial,
            episode: r.episode,
            step: r.step,
            robot_x: s.robot.x,
            robot_y: s.robot.y,
            robot_theta: s.robot.theta,
            robot_v: s.robot.v,
            human_x: s.human.x,
            human_y: s.human.y,
            human_theta: s.human.theta,
            human_v: s.human.v,
            robot_steer: r.robot_action.steer,
            robot_accel: r.robot_action.accel,
            human_action: r.human_action,
            human_steer: r.human_control.steer,
            human_accel: r.human_control.accel,
            phi_gt: truth.map(|t| t.phi),
            z_gt_progress: truth.map(|t| t.z[0]),
            z_gt_safety: truth.map(|t| t.z[1]),
            overlay: truth.map_or("", |t| overlay_name(t.overlay)).to_string(),
            b_y: r.posterior.b_y,
            i_int: u8::from(r.interacting),
            phi_hat: r.posterior.phi,
            z_hat_progress: r.posterior.z[0],
            z_hat_safety: r.posterior.z[1],
            ade_1: None,
            ade_h: None,
            fde_h: None,
            beta: r.beta,
            costs: r.costs.map(ToString::to_string).unwrap_or_default(),
            gated_fraction: r.costs.map(|c| c.gated_fraction),
        }
    }

    /// The joint state the row records (both cars after the step).
    pub fn state(&self) -> bait::sim::JointState {
        use bait::sim::{JointState, VehicleState};
        JointState {
            robot: VehicleState {
                x: self.robot_x,
                y: self.robot_y,
                theta: self.robot_theta,
                v: self.robot_v,
            },
            human: VehicleState {
                x: self.human_x,
                y: self.human_y,
                theta: self.human_theta,
                v: self.human_v,
            },
        }
    }

    /// Every number of the row but the indices and the cost terms' text: the states, the
    /// actions, the belief and the posterior, and the optional columns that are not empty.
    /// A record no NaN or ±∞ has reached has only finite ones.
    pub fn numbers(&self) -> impl Iterator<Item = f64> {
        let always = [
            self.robot_x,
            self.robot_y,
            self.robot_theta,
            self.robot_v,
            self.human_x,
            self.human_y,
            self.human_theta,
            self.human_v,
            self.robot_steer,
            self.robot_accel,
            self.human_steer,
            self.human_accel,
            self.b_y,
            self.phi_hat,
            self.z_hat_progress,
            self.z_hat_safety,
        ];
        let optional = [
            self.phi_gt,
            self.z_gt_progress,
            self.z_gt_safety,
            self.ade_1,
            self.ade_h,
            self.fde_h,
            self.beta,
            self.gated_fraction,
        ];
        always.into_iter().chain(optional.into_iter().flatten())
    }
}

impl EpisodeRecord {
    /// The row of a closed episode, with the human's latent state at its end when known.
    pub fn from_summary(
        controller: &str,
        trial: usize,
        e: &EpisodeSummary,
        truth: Option<GroundTruth>,
    ) -> Self {
        Self {
            controller: controller.to_string(),
            trial,
            episode: e.episode,
            lane_progress: e.outcome.lane_progress,
            merged: e.outcome.merged,
            collision: e.outcome.collision,
            min_distance: e.outcome.min_distance,
            phi_gt_end: truth.map(|t| t.phi),
            phi_hat_end: e.posterior.phi,
            beta: e.beta,
            offroad_steps: e.outcome.offroad_steps,
            steps: e.outcome.steps,
        }
    }
}

/// Wall-clock time of one control step (not part of the deterministic records).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepTiming {
    /// Filter update (ms).
    pub filter_ms: f64,
    /// Controller decision, i.e. planning (ms).
    pub plan_ms: f64,
}

/// A row of `timing.csv`: one step's wall-clock timing under the key of its row in
/// `steps.csv`, so that the two files join on (controller, trial, episode, step).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingRow {
    /// Controller name.
    pub controller: String,
    /// Trial index.
    pub trial: usize,
    /// Episode index (0-based).
    pub episode: usize,
    /// Step index within the episode (0-based).
    pub step: usize,
    /// Filter update (ms).
    pub filter_ms: f64,
    /// Controller decision, i.e. planning (ms).
    pub plan_ms: f64,
}

impl TimingRow {
    /// The timing of the step recorded as `step`.
    pub fn of(step: &StepRecord, timing: &StepTiming) -> Self {
        Self {
            controller: step.controller.clone(),
            trial: step.trial,
            episode: step.episode,
            step: step.step,
            filter_ms: timing.filter_ms,
            plan_ms: timing.plan_ms,
        }
    }
}

/// Why writing results failed.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// File system error, with the path.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// CSV serialisation error.
    #[error("{path}: {source}")]
    Csv {
        /// The file.
        path: String,
        /// The cause.
        source: csv::Error,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> WriteError + '_ {
    move |source| WriteError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Refuses a file `path` that [`write_atomic`] could not write: the nearest of its folders
/// that exists (the folder itself, or the one the write would create it in) is not a folder,
/// or a file cannot be made in it (tried with a temporary file, removed at once). A caller
/// that works for minutes before it writes checks this first.
pub fn check_writable_folder_of(path: &Path) -> Result<(), WriteError> {
    let folder = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let existing = nearest_existing(folder).unwrap_or(Path::new("."));
    if !existing.is_dir() {
        return Err(io_err(existing)(std::io::Error::new(
            std::io::ErrorKind::NotADirectory,
            format!("is not a folder, so {} cannot be written", path.display()),
        )));
    }
    let probe = existing.join(format!(
        ".bait-write-check-{:016x}-{}",
        host_tag(),
        std::process::id()
    ));
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&probe)
        .map_err(io_err(existing))?;
    std::fs::remove_file(&probe).map_err(io_err(&probe))
}

/// Writes `value` to `path` as pretty-printed JSON, atomically ([`write_atomic`]).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), WriteError> {
    let bytes = serde_json::to_vec_pretty(value).map_err(|e| io_err(path)(e.into()))?;
    write_atomic(path, &bytes)
}

/// Refuses a `path` that exists and is not a regular file, as [`write_atomic`] does: a writer
/// of several files checks them all first, so that none is written when one would be refused.
pub fn check_replaceable(path: &Path) -> Result<(), WriteError> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if !meta.file_type().is_file() => Err(WriteError::Io {
            path: path.display().to_string(),
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "exists and is not a regular file; refusing to replace it",
            ),
        }),
        _ => Ok(()),
    }
}

/// Writes `bytes` to `path` atomically (temp file in the same folder, fsync, rename, fsync of
/// the folder).
///
/// Refuses to replace anything but a regular file: renaming over a device such as
/// `/dev/null` would silently destroy it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    check_replaceable(path)?;
    publish(path, bytes, true).map(|_| ())
}

/// Writes `bytes` to `path` atomically as [`write_atomic`] does, but only where nothing is
/// at `path` yet: the whole file appears at once under its name (a hard link to the
/// finished temporary file), or not at all. Ok(false) when something was there (nothing
/// is written): of two processes that claim one folder at once, exactly one writes.
pub fn write_new_atomic(path: &Path, bytes: &[u8]) -> Result<bool, WriteError> {
    publish(path, bytes, false)
}

/// [`write_atomic`]'s body: the temporary file, then a rename over `path` (`replace`) or a
/// link that fails where `path` exists (Ok(false)).
fn publish(path: &Path, bytes: &[u8], replace: bool) -> Result<bool, WriteError> {
    if let Some(dir) = path.parent() {
        create_dirs_durably(dir)?;
    }
    // A name of its own per writer, so processes writing the same file at once (the shards
    // of a sweep claiming a shared config) never write into each other's temporary file.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{:016x}-{}-{n}.tmp", host_tag(), std::process::id()));
    let tmp = std::path::PathBuf::from(tmp);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(io_err(&tmp))?;
        f.write_all(bytes).map_err(io_err(&tmp))?;
        f.sync_all().map_err(io_err(&tmp))?;
        if replace {
            return std::fs::rename(&tmp, path).map(|()| true).map_err(io_err(path));
        }
        let linked = match std::fs::hard_link(&tmp, path) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
            // A file system without hard links (FAT, some network shares): the file is
            // created only where none is (so one writer still wins), then written. A
            // concurrent reader may see it half-written there, and takes it for another claim.
            Err(_) => create_new(path, bytes),
        };
        let _ = std::fs::remove_file(&tmp);
        linked
    })();
    if written.is_err() {
        // A failed write leaves neither a half-written file nor its temporary behind.
        let _ = std::fs::remove_file(&tmp);
    }
    let written = written?;
    sync_parent(path)?;
    Ok(written)
}

/// Creates the folder `dir` and any missing folder above it, each durable (the folder that
/// gained its entry synced): a file written into a fresh folder is not lost with the folder
/// after a power cut.
fn create_dirs_durably(dir: &Path) -> Result<(), WriteError> {
    let missing: Vec<&Path> = dir
        .ancestors()
        .take_while(|p| !p.as_os_str().is_empty() && std::fs::symlink_metadata(p).is_err())
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    for created in missing.iter().rev() {
        sync_parent(created)?;
    }
    Ok(())
}

/// Syncs the folder that holds `path`: a rename into it is durable once the folder's entry is
/// on disk too. Where the platform cannot open or sync a folder (it refuses with "invalid
/// input" or "unsupported") the rename is still atomic and this does nothing; any other
/// failure of the sync (an I/O error) is an error naming the folder.
fn sync_parent(path: &Path) -> Result<(), WriteError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let Ok(d) = std::fs::File::open(dir) else {
        return Ok(());
    };
    match d.sync_all() {
        Err(e)
            if !matches!(
                e.kind(),
                std::io::ErrorKind::InvalidInput | std::io::ErrorKind::Unsupported
            ) =>
        {
            Err(io_err(dir)(e))
        }
        _ => Ok(()),
    }
}

/// Writes `bytes` into a file created at `path` only where nothing is (Ok(false) where
/// something is), and syncs it: [`write_new_atomic`] where the file system has no hard links.
fn create_new(path: &Path, bytes: &[u8]) -> Result<bool, WriteError> {
    let mut f = match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Ok(false),
        Err(e) => return Err(io_err(path)(e)),
    };
    let written = f.write_all(bytes).and_then(|()| f.sync_all());
    if let Err(e) = written {
        // Not left half-written for the next run to take for another claim.
        let _ = std::fs::remove_file(path);
        return Err(io_err(path)(e));
    }
    Ok(true)
}

/// This machine's tag in the name of a temporary file ([`write_atomic`]): a hash of its host
/// name (Linux's `/proc/sys/kernel/hostname`; 0 where there is none), so that a folder shared
/// by several machines (a sweep's shards on a cluster's file system) tells whose process
/// wrote a temporary.
pub(crate) fn host_tag() -> u64 {
    static TAG: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *TAG.get_or_init(|| {
        let Ok(name) = std::fs::read_to_string("/proc/sys/kernel/hostname") else {
            return 0;
        };
        // FNV-1a: the same tag in every process and build on the machine.
        name.trim().bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
        })
    })
}

/// The writer of a temporary file of [`write_atomic`] named `name`: (host tag, process id),
/// or None for any other name.
/// Whether the file name `name` is that of a temporary file of [`write_atomic`] (by any
/// writer, running or not).
pub fn is_temporary(name: &str) -> bool {
    temporary_writer(name).is_some()
}

fn temporary_writer(name: &str) -> Option<(u64, u32)> {
    let tag = name.strip_suffix(".tmp")?.rsplit_once('.')?.1;
    let mut parts = tag.split('-');
    let (host, pid, n) = (parts.next()?, parts.next()?, parts.next()?);
    if parts.next().is_some() {
        return None;
    }
    writer_of(host, pid, n)
}

/// The writer (host tag, process id) that the parts `<host>-<pid>-<n>` of a temporary's or a
/// staging folder's name name: 16 hexadecimal digits, then two decimal numbers.
fn writer_of(host: &str, pid: &str, n: &str) -> Option<(u64, u32)> {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if host.len() != 16 || !digits(pid) || !digits(n) {
        return None;
    }
    Some((u64::from_str_radix(host, 16).ok()?, pid.parse().ok()?))
}

/// Whether this machine can tell a dead writer ([`dead_writer`]): it has a host name to tag
/// with, and `/proc` to look a process up in.
fn tells_dead_writers() -> bool {
    host_tag() != 0 && Path::new("/proc/self").exists()
}

/// Whether `(host, pid)` (a temporary's or a staging folder's writer) is a process of this
/// machine that is no longer running (by `/proc`), and not this one.
fn dead_writer((host, pid): (u64, u32)) -> bool {
    host == host_tag() && pid != std::process::id() && !Path::new("/proc").join(pid.to_string()).exists()
}

/// Removes the temporary files [`write_atomic`] left in `dir` and the folders below it (to
/// `depth` levels) when a process was killed between writing and renaming one: those written
/// on this machine by a process that is no longer running (by `/proc`; where there is no
/// `/proc`, none is removed). A temporary of another machine, or of a process still running
/// (another shard of a sweep writing into the same folder), is left alone. Returns how many
/// were removed.
pub fn remove_dead_writers_temporaries(dir: &Path, depth: usize) -> usize {
    if !tells_dead_writers() {
        return 0;
    }
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let Ok(kind) = entry.file_type() else { continue };
        if kind.is_dir() {
            if depth > 0 {
                removed += remove_dead_writers_temporaries(&path, depth - 1);
            }
            continue;
        }
        let writer = entry.file_name().to_str().and_then(temporary_writer);
        if kind.is_file() && writer.is_some_and(dead_writer) && std::fs::remove_file(&path).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Whether the file at `path` holds exactly `expected`, read no further than one byte past
/// its length ([`bait::config::read_bounded`]): an output folder's copy of the run's
/// configuration or grid is compared so, never read whole (it might be `/dev/zero`, or a
/// large file put there by mistake, which would be read into memory until the process is
/// killed). An error is one of opening or reading the file.
pub fn holds_exactly(path: &Path, expected: &[u8]) -> std::io::Result<bool> {
    match bait::config::read_bounded(path, expected.len() as u64, "the file expected") {
        Ok(bytes) => Ok(bytes == expected),
        // `read_bounded` refuses a longer file as invalid data; any other such error is no
        // reason to take the file for `expected` either.
        Err(e) if e.kind() == std::io::ErrorKind::InvalidData => Ok(false),
        Err(e) => Err(e),
    }
}

/// The field names of a struct that derives `Deserialize`, in declaration order: the header
/// line the csv crate writes for its derived `Serialize` with a first row (and only then).
/// serde's derived `Deserialize` asks for a struct by its field names
/// (`deserialize_struct`); they are read off that call and nothing is deserialised. Empty for
/// a type that does not deserialise as a struct. The two agree for plain derived structs, as
/// every record type here is; `#[serde(alias)]` would add names, and `flatten` or
/// `skip_serializing_if` would make the written header differ (the record types' tests
/// compare them).
pub fn field_names<'de, T: Deserialize<'de>>() -> &'static [&'static str] {
    struct Fields<'f>(&'f mut &'static [&'static str]);
    impl<'de> Deserializer<'de> for Fields<'_> {
        type Error = de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(de::Error::custom("not a struct"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            *self.0 = fields;
            Err(de::Error::custom("only the field names are read"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
            option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
            ignored_any
        }
    }
    let mut fields: &'static [&'static str] = &[];
    // The call fails once it has the names: there is nothing to deserialise.
    let _ = T::deserialize(Fields(&mut fields));
    fields
}

/// Serialises rows to CSV text with a header line, also when there are no rows.
///
/// The csv crate writes the header with the first row; with no rows the header is written
/// from the field names of `T` (its derived `Deserialize` lists them), the same line. Rows
/// are written by the csv crate alone. A row type without field names (not a struct) gets no
/// header line, as it gets none with rows.
pub fn to_csv<'de, T: Serialize + Deserialize<'de>>(
    rows: &[T],
    path_for_errors: &Path,
) -> Result<Vec<u8>, WriteError> {
    let csv_err = |source| WriteError::Csv {
        path: path_for_errors.display().to_string(),
        source,
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    if rows.is_empty() {
        let fields = field_names::<T>();
        if !fields.is_empty() {
            w.write_record(fields).map_err(csv_err)?;
        }
    }
    for r in rows {
        w.serialize(r).map_err(csv_err)?;
    }
    w.into_inner().map_err(|e| WriteError::Io {
        path: path_for_errors.display().to_string(),
        source: e.into_error(),
    })
}

/// Writes rows as a CSV file atomically, with its header line also when there are no rows
/// ([`to_csv`]).
pub fn write_csv<'de, T: Serialize + Deserialize<'de>>(path: &Path, rows: &[T]) -> Result<(), WriteError> {
    let bytes = to_csv(rows, path)?;
    write_atomic(path, &bytes)
}

/// A CSV file that grows by whole rows while a run goes on (a vehicle node's steps and safety
/// events), so that keeping it on disk costs each row once instead of rewriting the file.
///
/// [`CsvLog::create`] writes the header line (atomically, [`write_atomic`]) and refuses a file
/// that exists; each [`CsvLog::append`] then adds its rows to the end of the file in one
/// `write` and syncs them to disk before it returns. A killed process leaves every appended
/// row whole (a signal does not cut a write to a regular file short); only a power loss
/// during an append can leave that append's last line partial.
#[derive(Debug)]
pub struct CsvLog<T> {
    path: std::path::PathBuf,
    file: std::fs::File,
    /// The file's length after the last append that succeeded (the header line at first).
    len: u64,
    rows: std::marker::PhantomData<fn(&T)>,
}

impl<T: Serialize + de::DeserializeOwned> CsvLog<T> {
    /// Creates `path` holding the header line of `T`'s rows ([`to_csv`] of no rows), making
    /// its folder when it is missing; refuses a path that exists, so no earlier file is
    /// overwritten or added to.
    pub fn create(path: &Path) -> Result<Self, WriteError> {
        if std::fs::symlink_metadata(path).is_ok() {
            return Err(io_err(path)(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "exists; refusing to overwrite or add to it",
            )));
        }
        let header = to_csv::<T>(&[], path)?;
        write_atomic(path, &header)?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io_err(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            len: header.len() as u64,
            rows: std::marker::PhantomData,
        })
    }

    /// Appends `rows` (no header line) and syncs the file's data to disk. An append that
    /// fails (a full disk) is cut off the file again where the disk lets it be, so that
    /// appending the same rows later leaves no partial line before them.
    pub fn append(&mut self, rows: &[T]) -> Result<(), WriteError> {
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        for r in rows {
            w.serialize(r).map_err(|source| WriteError::Csv {
                path: self.path.display().to_string(),
                source,
            })?;
        }
        let bytes = w.into_inner().map_err(|e| io_err(&self.path)(e.into_error()))?;
        match self.file.write_all(&bytes).and_then(|()| self.file.sync_data()) {
            Ok(()) => {
                self.len += bytes.len() as u64;
                Ok(())
            }
            Err(e) => {
                // Best effort: the error that counts is the write's.
                let _ = self.file.set_len(self.len);
                Err(io_err(&self.path)(e))
            }
        }
    }

    /// Cuts the file back to its header line, as if no row had been appended, and syncs it.
    pub fn clear(&mut self) -> Result<(), WriteError> {
        let header = to_csv::<T>(&[], &self.path)?.len() as u64;
        self.file.set_len(header).map_err(io_err(&self.path))?;
        // The file is this long now, whether or not the sync below succeeds.
        self.len = header;
        self.file.sync_data().map_err(io_err(&self.path))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// What `path`, which is no folder, is instead: a file, a broken symbolic link (one whose
/// target does not exist), or nothing.
pub fn what_is(path: &Path) -> &'static str {
    match (std::fs::symlink_metadata(path), std::fs::metadata(path)) {
        (Err(_), _) => "does not exist",
        (Ok(_), Err(_)) => "is a broken symbolic link",
        (Ok(_), Ok(_)) => "is not a folder",
    }
}

/// Refuses (saying why) an output folder `out` that is a file or a broken symbolic link, or
/// lies under one: the nearest of `out` and its parents that exists, as a link or not, must
/// be a folder. A missing `out` is made when it is written.
pub fn check_output_folder(out: &Path) -> Result<(), String> {
    match nearest_existing(out) {
        Some(p) if !p.is_dir() && p == out => Err(format!("{} {}", out.display(), what_is(p))),
        Some(p) if !p.is_dir() => Err(format!("{}: {} {}", out.display(), p.display(), what_is(p))),
        _ => Ok(()),
    }
}

/// The nearest of `path` and its parents that exists, as a link or not (None for a relative
/// path none of whose parents exists).
fn nearest_existing(path: &Path) -> Option<&Path> {
    path.ancestors()
        .filter(|p| !p.as_os_str().is_empty())
        .find(|p| std::fs::symlink_metadata(p).is_ok())
}

/// The first entry under the folder `out` that `owns` does not claim, as a path relative to
/// `out`: what a folder written whole ([`staging_folder`], [`swap_in`]) must not replace.
/// `owns(rel, is_dir)` is asked of every entry with its `/`-separated path relative to `out`,
/// and a claimed folder is searched in turn. Ok(None) when every entry is claimed or `out`
/// does not exist; Err (why) when `out` is no folder or cannot be read.
pub fn foreign_entry(
    out: &Path,
    owns: impl Fn(&str, bool) -> bool,
) -> Result<Option<std::path::PathBuf>, String> {
    match std::fs::symlink_metadata(out) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => return Err("exists and is not a folder".into()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e.to_string()),
    }
    let mut stack = vec![out.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).map_err(|e| e.to_string())? {
            let path = entry.map_err(|e| e.to_string())?.path();
            let is_dir = std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_dir());
            let rel = path.strip_prefix(out).unwrap_or(&path).to_path_buf();
            let rel_text: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
            if !owns(&rel_text.join("/"), is_dir) {
                return Ok(Some(rel));
            }
            if is_dir {
                stack.push(path);
            }
        }
    }
    Ok(None)
}

/// The name of the folder `out` names, if it names one of its own: its last component a
/// name, not `.`, `..` or a root (a folder written whole is made beside it under a name of
/// its own, [`staging_folder`], then moved into place).
pub fn folder_name(out: &Path) -> Option<&std::ffi::OsStr> {
    match out.components().next_back() {
        Some(std::path::Component::Normal(name)) => Some(name),
        _ => None,
    }
}

/// The folder that holds `out` (`.` for a bare name).
fn folder_of(out: &Path) -> &Path {
    match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// A fresh, empty folder beside `out` (`.<name>.<tag>-<host>-<pid>-<n>`, the host as in a
/// temporary file's name) to write a folder whole in,
/// before [`swap_in`] puts it in place of `out`. `out` must name a folder of its own (its
/// last component a name, not `.`, `..` or a root).
pub fn staging_folder(out: &Path, tag: &str) -> Result<std::path::PathBuf, WriteError> {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let io = |path: &Path, source| WriteError::Io {
        path: path.display().to_string(),
        source,
    };
    let Some(name) = folder_name(out) else {
        return Err(io(
            out,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "names no folder of its own (the folder is made beside it, then moved into place): give its name",
            ),
        ));
    };
    let name = name.to_string_lossy();
    let parent = folder_of(out);
    std::fs::create_dir_all(parent).map_err(|e| io(parent, e))?;
    loop {
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = parent.join(format!(
            ".{name}.{tag}-{:016x}-{}-{n}",
            host_tag(),
            std::process::id()
        ));
        match std::fs::create_dir(&p) {
            Ok(()) => return Ok(p),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io(&p, e)),
        }
    }
}

/// Puts the finished folder `staged` ([`staging_folder`]) in place of `out`, and removes the
/// old one (if any). A reader sees the old folder or the new one, never a mixture, and no file
/// of the old one survives.
///
/// On Linux the two folders trade places in one atomic exchange (`renameat2` with
/// `RENAME_EXCHANGE`), so that `out` exists at every instant, also when the process is killed
/// during the swap (the old folder is then left at `staged`'s hidden name). Where the file
/// system or the system cannot exchange, the old folder is renamed away and the new one
/// renamed in (the old one back if that fails): a kill between those two renames leaves `out`
/// missing and both folders under hidden names beside it.
pub fn swap_in(staged: &Path, out: &Path) -> Result<(), WriteError> {
    let io = |path: &Path, source| WriteError::Io {
        path: path.display().to_string(),
        source,
    };
    if std::fs::symlink_metadata(out).is_err() {
        std::fs::rename(staged, out).map_err(|e| io(out, e))?;
        return sync_parent(out);
    }
    if exchange(staged, out).map_err(|e| io(out, e))? {
        // Durable before the old folder goes: a power cut cannot undo the swap after it.
        sync_parent(out)?;
        return std::fs::remove_dir_all(staged).map_err(|e| io(staged, e));
    }
    let old = staging_folder(out, "old")?;
    std::fs::remove_dir(&old).map_err(|e| io(&old, e))?;
    std::fs::rename(out, &old).map_err(|e| io(out, e))?;
    if let Err(e) = std::fs::rename(staged, out) {
        let _ = std::fs::rename(&old, out);
        return Err(io(out, e));
    }
    sync_parent(out)?;
    std::fs::remove_dir_all(&old).map_err(|e| io(&old, e))
}

/// Writes the folder `out` whole: `write` fills a fresh folder beside it ([`staging_folder`],
/// named with `tag`), which then replaces `out` ([`swap_in`]). On any failure the staged
/// folder is removed and `out` is left as it was. Once `out` is in place, the staging folders
/// of `out` that killed writers left beside it are removed ([`remove_dead_writers_staging`]).
pub fn write_whole<T, E: From<WriteError>>(
    out: &Path,
    tag: &str,
    write: impl FnOnce(&Path) -> Result<T, E>,
) -> Result<T, E> {
    let staged = staging_folder(out, tag)?;
    let written = write(&staged).and_then(|t| {
        swap_in(&staged, out)?;
        Ok(t)
    });
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&staged);
    } else {
        remove_dead_writers_staging(out);
    }
    written
}

/// The writer (host tag, process id) of the staging folder named `entry` of the folder named
/// `name` ([`staging_folder`]), or None for any other name.
fn staging_writer(name: &str, entry: &str) -> Option<(u64, u32)> {
    let rest = entry.strip_prefix('.')?.strip_prefix(name)?.strip_prefix('.')?;
    let mut parts = rest.rsplitn(4, '-');
    let (n, pid, host, tag) = (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
    // A tag has no dot: `.a.b.export-…` is the staging folder of `a.b`, not of `a`.
    if tag.is_empty() || tag.contains('.') {
        return None;
    }
    writer_of(host, pid, n)
}

/// Removes the staging folders of `out` ([`staging_folder`]) beside it that a process of this
/// machine left when it was killed before or during its swap (a killed export or analysis);
/// those of running processes and of other machines are left alone. Returns how many were
/// removed. Where there is no `/proc`, none is.
pub fn remove_dead_writers_staging(out: &Path) -> usize {
    let Some(name) = folder_name(out).and_then(|n| n.to_str()) else {
        return 0;
    };
    if !tells_dead_writers() {
        return 0;
    }
    let Ok(entries) = std::fs::read_dir(folder_of(out)) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let writer = entry.file_name().to_str().and_then(|e| staging_writer(name, e));
        let folder = entry.file_type().is_ok_and(|t| t.is_dir());
        if folder && writer.is_some_and(dead_writer) && std::fs::remove_dir_all(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Swaps the entries `a` and `b` atomically: Ok(true) when done, Ok(false) where the file
/// system or the system cannot (nothing changed).
#[cfg(any(target_os = "linux", target_os = "android"))]
fn exchange(a: &Path, b: &Path) -> std::io::Result<bool> {
    use rustix::fs::{renameat_with, RenameFlags, CWD};
    use rustix::io::Errno;
    match renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE) {
        Ok(()) => Ok(true),
        // EPERM: a sandbox that filters the system call.
        Err(Errno::INVAL | Errno::NOSYS | Errno::OPNOTSUPP | Errno::PERM) => Ok(false),
        Err(e) => Err(e.into()),
    }
}

/// Swaps the entries `a` and `b` atomically: never possible here (Ok(false)).
#[cfg(not(any(target_os = "linux", target_os = "android")))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<bool> {
    Ok(false)
}

/// Why reading a records file failed.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file could not be read as CSV: from [`read_csv`], a row that did not parse (the
    /// csv crate's message, with its record and field); from the label readers, a failure
    /// that belongs to no row (they name a row's own line themselves).
    #[error("{path}: {source}")]
    Csv {
        /// The file.
        path: String,
        /// The cause.
        source: csv::Error,
    },
}

/// The line each record of a CSV text starts on. The csv crate's own count
/// ([`csv::Position::line`]) is one short after a CRLF line end and for the first record
/// after a blank line (BurntSushi/rust-csv#395, #208), and counts no CR-only line end, so
/// lines are counted here from the records' byte offsets, which are exact. A line ends at
/// each LF (after a CR or not); in a file without any LF (old Mac files), at each CR. So a
/// CR inside a quoted cell of an LF or CRLF file is no line end, as an editor shows it.
pub struct RecordLines {
    /// Where the previous record starts.
    offset: usize,
    /// Its line.
    line: u64,
    /// The byte that ends a line in this text.
    line_end: u8,
}

impl RecordLines {
    /// Counting from the first line of `text`, the text the records will be read from.
    pub fn new(text: &[u8]) -> Self {
        let line_end = if text.contains(&b'\n') { b'\n' } else { b'\r' };
        Self {
            offset: 0,
            line: 1,
            line_end,
        }
    }

    /// The line of the record of `text` at `pos` (called for the records in file order).
    pub fn of(&mut self, text: &[u8], pos: &csv::Position) -> u64 {
        // A record's offset may point at the end of the line before it (the LF of a CRLF)
        // or at skipped blank lines: no record starts with a line end.
        let mut start = usize::try_from(pos.byte()).map_or(text.len(), |b| b.min(text.len()));
        while matches!(text.get(start), Some(b'\r' | b'\n')) {
            start += 1;
        }
        let passed = &text[self.offset.min(start)..start];
        self.line += passed.iter().filter(|&&b| b == self.line_end).count() as u64;
        self.offset = start;
        self.line
    }
}

/// What is wrong with a row the csv crate refuses, naming the column of a cell where it
/// names one (the csv crate names its index); None for an error of no row (reading).
pub fn csv_row_fault(kind: &csv::ErrorKind, headers: &csv::StringRecord) -> Option<String> {
    let column = |i: usize| headers.get(i).map(|name| format!("column `{name}`"));
    match kind {
        csv::ErrorKind::Utf8 { err, .. } => Some(format!(
            "{}: invalid UTF-8",
            column(err.field()).unwrap_or_else(|| format!("cell {}", err.field().saturating_add(1)))
        )),
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => Some(format!("the row has {len} cells, the header {expected_len}")),
        csv::ErrorKind::Deserialize { err, .. } => Some(
            match err.field().and_then(|i| usize::try_from(i).ok()).and_then(column) {
                Some(column) => format!("{column}: {}", err.kind()),
                None => err.to_string(),
            },
        ),
        _ => None,
    }
}

/// The longest line a CSV file read back may have ([`read_csv`], [`LineLimited`]): 1 MiB.
/// A records file is streamed (a full experiment's `steps.csv` can be hundreds of MB, so no
/// whole-file limit fits), but the csv crate holds a record whole until it ends: a path such
/// as `/dev/zero`, or a large file of garbage with no line break, would otherwise be read
/// into memory until the process is killed. The bound is on physical lines: a quoted cell
/// over many short lines can still make one record larger, as far as the file goes. No line
/// bait writes comes near this (a `steps.csv` row is well under 1 kB), nor would one typed by
/// hand.
pub const MAX_CSV_LINE_BYTES: u64 = 1 << 20;

/// A line of a CSV file longer than [`MAX_CSV_LINE_BYTES`]: the error inside the
/// [`std::io::Error`] a [`LineLimited`] reader returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {}", Self::reason())]
pub struct LineTooLong {
    /// The line (1-based; counted as [`RecordLines`] counts them).
    pub line: u64,
}

impl LineTooLong {
    /// What is wrong with the line.
    pub fn reason() -> String {
        format!(
            "longer than {} MiB: not a CSV file of rows",
            MAX_CSV_LINE_BYTES >> 20
        )
    }

    /// The line too long that `e` reports, if `e` is one from a [`LineLimited`] reader
    /// (also as the csv crate wraps it).
    pub fn of(e: &std::io::Error) -> Option<Self> {
        e.get_ref()?.downcast_ref::<Self>().copied()
    }
}

/// A reader that refuses, with an [`std::io::Error`] holding a [`LineTooLong`], a line
/// longer than [`MAX_CSV_LINE_BYTES`] once it has passed no more than that: lines end at an
/// LF or a CR. Everything else is passed through as read.
#[derive(Debug)]
pub struct LineLimited<R> {
    inner: R,
    /// Bytes since the last line end.
    run: u64,
    /// LFs and CRs passed.
    lf: u64,
    cr: u64,
}

impl<R> LineLimited<R> {
    /// Reads `inner`.
    pub fn new(inner: R) -> Self {
        Self {
            inner,
            run: 0,
            lf: 0,
            cr: 0,
        }
    }

    /// The line being read: counted at its LFs, or at its CRs while no LF has been met (a
    /// file of CR line ends, as [`RecordLines`] counts it).
    fn line(&self) -> u64 {
        1 + if self.lf > 0 { self.lf } else { self.cr }
    }
}

impl<R: std::io::Read> std::io::Read for LineLimited<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            match b {
                b'\n' => (self.lf, self.run) = (self.lf + 1, 0),
                b'\r' => (self.cr, self.run) = (self.cr + 1, 0),
                _ => {
                    self.run += 1;
                    if self.run > MAX_CSV_LINE_BYTES {
                        return Err(std::io::Error::new(
                            std::io::ErrorKind::InvalidData,
                            LineTooLong { line: self.line() },
                        ));
                    }
                }
            }
        }
        Ok(n)
    }
}

/// Reads every row of a CSV file with a header line (the inverse of [`write_csv`]), streamed:
/// a line longer than [`MAX_CSV_LINE_BYTES`] is refused ([`LineTooLong`]), naming the file
/// and the line, after reading no more than that.
pub fn read_csv<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, ReadError> {
    let file = std::fs::File::open(path).map_err(|source| ReadError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let refused = |source| ReadError::Csv {
        path: path.display().to_string(),
        source,
    };
    let mut reader = csv::Reader::from_reader(LineLimited::new(file));
    // The header line is read first: the csv crate's `deserialize` drops an error reading it
    // (a header line too long would be a table without rows).
    reader.headers().map_err(refused)?;
    reader
        .deserialize()
        .collect::<Result<Vec<T>, _>>()
        .map_err(refused)
}

#[cfg(test)]
impl StepRecord {
    /// A step row with every column set (a fixture for the tests).
    pub(crate) fn example() -> Self {
        StepRecord {
            controller: "bait-adapt".into(),
            trial: 1,
            episode: 2,
            step: 3,
            robot_x: 0.5,
            robot_y: -1.25,
            robot_theta: 0.1,
            robot_v: 2.0,
            human_x: 3.0,
            human_y: 1.5,
            human_theta: -0.1,
            human_v: 1.0,
            robot_steer: 0.0,
            robot_accel: 0.5,
            human_action: 7,
            human_steer: 0.05,
            human_accel: -0.5,
            phi_gt: Some(0.7),
            z_gt_progress: None,
            z_gt_safety: Some(0.3),
            overlay: "none".into(),
            b_y: 0.9,
            i_int: 1,
            phi_hat: 0.6,
            z_hat_progress: 0.4,
            z_hat_safety: 0.8,
            ade_1: Some(0.2),
            ade_h: None,
            fde_h: None,
            beta: Some(0.5),
            costs: "progress=1;safety=2".into(),
            gated_fraction: Some(0.25),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_file_is_written_once_and_never_over_another() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("claim.toml");
        assert!(write_new_atomic(&path, b"first").unwrap());
        assert!(!write_new_atomic(&path, b"second").unwrap());
        assert_eq!(std::fs::read(&path).unwrap(), b"first");
        // No temporary is left beside it, either way.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["claim.toml"]);
        // Without hard links, the file is created only where none is, the same way.
        let other = dir.path().join("other.toml");
        assert!(create_new(&other, b"one").unwrap());
        assert!(!create_new(&other, b"two").unwrap());
        assert_eq!(std::fs::read(&other).unwrap(), b"one");
    }

    #[test]
    fn a_killed_writers_temporaries_are_removed_and_no_other_file() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        std::fs::create_dir_all(root.join("bait-trust/shards/deeper")).unwrap();
        // A process that has exited: its pid is no longer running.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let here = host_tag();
        let name = |file: &str, host: u64, pid: u32| format!("{file}.{host:016x}-{pid}-3.tmp");
        let files = [
            (name("steps.csv", here, dead), true),
            (
                format!("bait-trust/shards/{}", name("trial-0001.json", here, dead)),
                true,
            ),
            // Init is running; this process is writing; another machine's is not ours to judge.
            (name("summary.json", here, 1), false),
            (name("timing.json", here, std::process::id()), false),
            (name("stats.json", here ^ 1, dead), false),
            // Below the depth searched, and names no writer of ours gives.
            (
                format!("bait-trust/shards/deeper/{}", name("x.json", here, dead)),
                false,
            ),
            ("bait-trust/shards/trial-0003.json.tmp".to_string(), false),
            ("notes.1-2.tmp".to_string(), false),
            ("steps.csv".to_string(), false),
        ];
        for (f, _) in &files {
            std::fs::write(root.join(f), "x").unwrap();
        }
        let removable = files.iter().filter(|(_, gone)| *gone).count();
        if host_tag() == 0 {
            // No host name to tell machines apart: nothing is removed.
            assert_eq!(remove_dead_writers_temporaries(root, 2), 0);
            return;
        }
        assert_eq!(remove_dead_writers_temporaries(root, 2), removable);
        for (f, gone) in &files {
            assert_eq!(!root.join(f).exists(), *gone, "{f}");
        }
        assert_eq!(temporary_writer(&name("out.csv", here, 42)), Some((here, 42)));
    }

    /// A scratch folder of a test, removed when dropped.
    fn scratch() -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix("bait-records-")
            .tempdir()
            .unwrap()
    }

    #[test]
    #[cfg(any(target_os = "linux", target_os = "android"))]
    fn a_folder_swapped_in_is_never_missing_to_a_reader() {
        use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::Relaxed};
        let tmp = scratch();
        let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
        std::fs::create_dir(&a).unwrap();
        std::fs::create_dir(&b).unwrap();
        // Where the file system (or a sandbox) cannot exchange two names, swap_in renames
        // twice and a reader can find the folder missing in between: the guarantee this test
        // names does not hold there, so it fails rather than skip.
        assert!(
            exchange(&a, &b).unwrap(),
            "{}: this file system cannot exchange two names (renameat2 RENAME_EXCHANGE), so \
             swap_in renames twice here",
            tmp.path().display()
        );
        std::fs::remove_dir(&a).unwrap();
        std::fs::remove_dir(&b).unwrap();
        let out = tmp.path().join("out");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("n"), "0").unwrap();
        let (done, missing) = (AtomicBool::new(false), AtomicUsize::new(0));
        std::thread::scope(|s| {
            // A reader that looks for the folder as fast as it can while it is replaced.
            s.spawn(|| {
                while !done.load(Relaxed) {
                    if std::fs::symlink_metadata(&out).is_err() {
                        missing.fetch_add(1, Relaxed);
                    }
                }
            });
            for i in 1..=400 {
                let staged = staging_folder(&out, "test").unwrap();
                std::fs::write(staged.join("n"), i.to_string()).unwrap();
                swap_in(&staged, &out).unwrap();
                assert_eq!(std::fs::read_to_string(out.join("n")).unwrap(), i.to_string());
            }
            done.store(true, Relaxed);
        });
        assert_eq!(missing.load(Relaxed), 0, "the folder's name was missing");
        // Nothing but the folder is left: no old folder, no staging folder.
        let left: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, ["out"]);
    }

    #[test]
    fn a_folder_written_whole_removes_the_staging_folders_killed_writers_left() {
        if !tells_dead_writers() {
            eprintln!("skipped: no host name or no /proc to tell a dead writer");
            return;
        }
        let tmp = scratch();
        let out = tmp.path().join("out");
        let dead = (100_000..4_194_304u32)
            .rev()
            .find(|p| !Path::new("/proc").join(p.to_string()).exists())
            .unwrap();
        let host = host_tag();
        let left = |name: String| {
            let p = tmp.path().join(name);
            std::fs::create_dir(&p).unwrap();
            std::fs::write(p.join("f"), "x").unwrap();
            p
        };
        // A killed export's folder; a running writer's; another machine's; another folder's.
        let killed = left(format!(".out.export-{host:016x}-{dead}-0"));
        let running = left(format!(".out.export-{host:016x}-{}-5", std::process::id()));
        let other_host = left(format!(".out.export-{:016x}-{dead}-0", host ^ 1));
        let other_folder = left(format!(".out.b.export-{host:016x}-{dead}-0"));
        write_whole(&out, "test", |d| {
            std::fs::write(d.join("n"), "1").map_err(io_err(d))
        })
        .unwrap();
        assert_eq!(std::fs::read_to_string(out.join("n")).unwrap(), "1");
        assert!(!killed.exists());
        for kept in [running, other_host, other_folder] {
            assert!(kept.join("f").exists(), "{}", kept.display());
        }
        assert_eq!(
            staging_writer("out", &format!(".out.old-{host:016x}-{dead}-3")),
            Some((host, dead))
        );
        assert_eq!(staging_writer("out", ".out.old-12-3"), None);
    }

    #[test]
    fn atomic_write_refuses_to_replace_a_non_regular_file() {
        let tmp = scratch();
        let dir = tmp.path().join("a-folder");
        std::fs::create_dir(&dir).unwrap();
        let err = write_atomic(&dir, b"x").unwrap_err();
        assert!(err.to_string().contains("not a regular file"), "{err}");
        assert!(dir.is_dir());
    }

    #[test]
    fn a_csv_log_grows_by_rows_to_what_write_csv_writes_and_refuses_an_existing_file() {
        let tmp = scratch();
        let rows: Vec<EpisodeRecord> = (0..3)
            .map(|episode| EpisodeRecord {
                controller: "bait-adapt".into(),
                trial: 1,
                episode,
                lane_progress: 0.1 * episode as f64,
                merged: episode == 1,
                collision: false,
                min_distance: 3.25,
                phi_gt_end: None,
                phi_hat_end: 0.5,
                beta: Some(1.0),
                offroad_steps: 0,
                steps: 75,
            })
            .collect();
        // A folder that does not exist yet: the log makes it.
        let path = tmp.path().join("run").join("episodes.csv");
        let mut log = CsvLog::<EpisodeRecord>::create(&path).unwrap();
        let header = std::fs::read_to_string(&path).unwrap();
        assert_eq!(header.as_bytes(), to_csv::<EpisodeRecord>(&[], &path).unwrap());
        log.append(&rows[..1]).unwrap();
        log.append(&rows[1..]).unwrap();
        let whole = tmp.path().join("whole.csv");
        write_csv(&whole, &rows).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&whole).unwrap());
        // An existing file is neither overwritten nor added to.
        let err = CsvLog::<EpisodeRecord>::create(&path).unwrap_err();
        assert!(err.to_string().contains("refusing"), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&whole).unwrap());
    }

    #[test]
    fn atomic_write_leaves_no_temp_file() {
        let tmp = scratch();
        // A folder that does not exist yet: the write makes it.
        let dir = tmp.path().join("records");
        let path = dir.join("x.csv");
        write_atomic(&path, b"a,b\n1,2\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"a,b\n1,2\n");
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["x.csv"], "only the file itself is left");
    }

    /// Asserts that `T`'s table without rows is the header line alone, the very line the csv
    /// crate writes before `row`, and that the table of `row` is the csv crate's own output.
    fn assert_headed_without_rows<T: Serialize + for<'de> Deserialize<'de>>(row: T) {
        let path = Path::new("x.csv");
        let one = to_csv(std::slice::from_ref(&row), path).unwrap();
        let mut plain = csv::Writer::from_writer(Vec::new());
        plain.serialize(&row).unwrap();
        assert_eq!(one, plain.into_inner().unwrap(), "rows are the csv crate's bytes");
        let first_line = one.split_inclusive(|&b| b == b'\n').next().unwrap();
        let none = to_csv::<T>(&[], path).unwrap();
        assert_eq!(
            String::from_utf8_lossy(&none),
            String::from_utf8_lossy(first_line),
            "the header of no rows"
        );
    }

    #[test]
    fn a_table_without_rows_is_its_header_line() {
        assert_headed_without_rows(StepRecord::example());
        assert_headed_without_rows(EpisodeRecord {
            controller: "keep-lane".into(),
            trial: 0,
            episode: 4,
            lane_progress: 12.5,
            merged: true,
            collision: false,
            min_distance: 3.25,
            phi_gt_end: None,
            phi_hat_end: 0.5,
            beta: None,
            offroad_steps: 0,
            steps: 75,
        });
        assert_headed_without_rows(StepTiming {
            filter_ms: 0.5,
            plan_ms: 12.0,
        });
        assert_headed_without_rows(TimingRow {
            controller: "bait-adapt".into(),
            trial: 1,
            episode: 2,
            step: 3,
            filter_ms: 0.5,
            plan_ms: 12.0,
        });
        // Read back, a header alone is a table of no rows.
        let tmp = scratch();
        let path = tmp.path().join("episodes.csv");
        write_csv::<EpisodeRecord>(&path, &[]).unwrap();
        assert!(std::fs::read_to_string(&path)
            .unwrap()
            .starts_with("controller,trial,episode,lane_progress,"));
        assert_eq!(read_csv::<EpisodeRecord>(&path).unwrap(), []);
        // A row type without field names has no header to write, with or without rows.
        assert_eq!(to_csv::<(u8, u8)>(&[], &path).unwrap(), b"");
        assert_eq!(to_csv(&[(1u8, 2u8)], &path).unwrap(), b"1,2\n");
    }

    #[test]
    fn a_file_is_compared_reading_no_more_than_a_byte_past_what_it_should_hold() {
        let tmp = scratch();
        let path = tmp.path().join("config.toml");
        for (text, holds) in [
            (&b"seed = 1\n"[..], true),
            (b"seed = 1\n\n", false),
            (b"seed = 1", false),
        ] {
            std::fs::write(&path, text).unwrap();
            assert_eq!(holds_exactly(&path, b"seed = 1\n").unwrap(), holds, "{text:?}");
        }
        let missing = holds_exactly(&tmp.path().join("missing"), b"").unwrap_err();
        assert_eq!(missing.kind(), std::io::ErrorKind::NotFound);
        // Read whole, /dev/zero would take all the memory.
        #[cfg(unix)]
        assert!(!holds_exactly(Path::new("/dev/zero"), b"seed = 1\n").unwrap());
    }

    #[test]
    #[cfg(unix)]
    fn a_csv_line_longer_than_the_limit_is_refused_naming_the_file_and_the_line() {
        // /dev/zero never ends and holds no line break: the csv crate holds a record until
        // its line ends, so the first would grow until the process was killed.
        let e = read_csv::<EpisodeRecord>(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: line 1: longer than 1 MiB: not a CSV file of rows"
        );
        // A header, then a row of exactly the longest line (a controller name filling it),
        // read back; a byte more is refused at its line, after a CRLF line end too.
        let tmp = scratch();
        let path = tmp.path().join("episodes.csv");
        let row = |controller: String| EpisodeRecord {
            controller,
            trial: 0,
            episode: 0,
            lane_progress: 1.5,
            merged: true,
            collision: false,
            min_distance: 2.0,
            phi_gt_end: None,
            phi_hat_end: 0.5,
            beta: None,
            offroad_steps: 0,
            steps: 75,
        };
        let rest = to_csv(&[row(String::new())], &path).unwrap();
        let rest = rest.split(|&b| b == b'\n').nth(1).unwrap().len();
        let longest = row("c".repeat(MAX_CSV_LINE_BYTES as usize - rest));
        write_csv(&path, std::slice::from_ref(&longest)).unwrap();
        assert_eq!(
            read_csv::<EpisodeRecord>(&path).unwrap(),
            std::slice::from_ref(&longest)
        );
        let mut over = longest;
        over.controller.push('c');
        let text = String::from_utf8(to_csv(&[over], &path).unwrap()).unwrap();
        for text in [text.clone(), text.replace('\n', "\r\n")] {
            std::fs::write(&path, text).unwrap();
            let e = read_csv::<EpisodeRecord>(&path).unwrap_err().to_string();
            assert_eq!(
                e,
                format!(
                    "{}: line 2: longer than 1 MiB: not a CSV file of rows",
                    path.display()
                )
            );
        }
    }
}
