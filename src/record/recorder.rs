//! The recorder thread and its taps, and the lockstep recorder.
//!
//! `serve` wiring (the taps are what the cycle side and the control plane
//! push into; every push is one wait-free `Copy` into a preallocated ring):
//!
//! ```text
//! record::check_dir(dir)?                      // before READY: clear error if not writable
//! let (recorder, taps) = Recorder::start(cfg, metadata)?;
//! Attachments { cycle_records: Some(taps.cycle_records),
//!               sensor_records: Some(taps.sensor_records), .. }
//! EventLogger::forward_to(taps.events)         // /gateway/log (cycle events)
//! (gateway::control_plane::logging's tap, subscribed here)    // /gateway/log (control-plane warnings)
//! … recorder.stats() for /metrics …
//! recorder.stop()?                             // after the gateway stopped: summary written
//! ```

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use super::RecordError;
use super::session::{Metadata, RecorderConfig, RecorderStats, Sessions, Shared, Target};
use crate::cycle::event::GatewayEvent;
use crate::cycle::event_ring::{EventSink, EventSource, event_ring};
use crate::cycle::record::{CycleRecord, RecordSink};
use crate::ft::SampleRecord;
use crate::platform::clock;
use crate::platform::shutdown::{Reason, Shutdown};
use crate::record::control_log::ControlLogSubscription;
use crate::time::UnixNs;

/// Cycle records the ring holds: 16 s at 4 ms.
pub const CYCLE_RING: usize = 4096;
/// Sensor samples the ring holds: 2.3 s at 7 kHz.
pub const SAMPLE_RING: usize = 16384;
/// Events the ring holds.
pub const EVENT_RING: usize = 1024;
/// How often the thread drains the rings.
const DRAIN_PERIOD: Duration = Duration::from_millis(20);

/// Checks that recordings can be written into `dir` (creating it if
/// missing): call before the gateway reports READY.
pub fn check_dir(dir: &Path) -> Result<(), RecordError> {
    let bad = |source| RecordError::Dir {
        dir: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(bad)?;
    probe_writable(dir).map_err(bad)
}

use crate::platform::fs::probe_writable;

/// Checks that `target` can be written: a directory as [`check_dir`]; a file by
/// opening it for writing, so a directory, a missing or read-only location is an
/// error naming the file before anything runs. Its directory must exist (a missing
/// one is refused, not created: a typo in a path is not a new directory); an existing
/// file is refused unless `overwrite` (`--force`), and then left as it is until the
/// recording replaces it; a file the check creates is removed again.
pub(crate) fn check_target(target: &Target, overwrite: bool) -> Result<(), RecordError> {
    match target {
        Target::Dir(dir) => check_dir(dir),
        Target::LiveOnly => Ok(()),
        Target::File(path) => {
            let bad = |source| RecordError::Create {
                path: path.clone(),
                source,
            };
            let refuse = |kind, why: String| Err(bad(std::io::Error::new(kind, why)));
            if path.is_dir() {
                return refuse(
                    std::io::ErrorKind::IsADirectory,
                    "it is a directory, not a file name (e.g. DIR/run.mcap)".into(),
                );
            }
            let parent = path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            if !parent.exists() {
                return refuse(
                    std::io::ErrorKind::NotFound,
                    format!(
                        "its directory {} does not exist (create it first: mkdir -p {})",
                        parent.display(),
                        parent.display()
                    ),
                );
            }
            let existed = path.exists();
            if existed && !overwrite {
                return refuse(
                    std::io::ErrorKind::AlreadyExists,
                    "the file exists: pass --force to replace it, or name a new file".into(),
                );
            }
            std::fs::OpenOptions::new()
                .write(true)
                .create(true)
                .truncate(false)
                .open(path)
                .map_err(bad)?;
            if !existed {
                std::fs::remove_file(path).map_err(bad)?;
            }
            Ok(())
        }
    }
}

/// The producers the running gateway pushes into.
pub struct RecorderTaps {
    /// For `Attachments::cycle_records`.
    pub cycle_records: (rtrb::Producer<CycleRecord>, Arc<AtomicU64>),
    /// For `Attachments::sensor_records` (its drops are counted by the
    /// sensor task's health snapshot, `recorder_dropped`; hand that count to
    /// [`Recorder::set_sensor_dropped`] to have it recorded).
    pub sensor_records: rtrb::Producer<SampleRecord>,
    /// For `EventLogger::forward_to` (or `Attachments::events` where no
    /// control-plane logger runs).
    pub events: EventSink,
}

/// The recorder thread.
pub struct Recorder {
    thread: Option<JoinHandle<RecorderStats>>,
    /// The thread's own token, stopped by `stop` (after the gateway's cycle
    /// thread and sensor task ended, so their last records are flushed).
    stop: Shutdown,
    shared: Arc<Shared>,
}

struct Feeds {
    cycles: rtrb::Consumer<CycleRecord>,
    samples: rtrb::Consumer<SampleRecord>,
    events: EventSource,
}

impl Recorder {
    /// Checks the target, then starts the thread; the taps go to the gateway.
    /// `log_time` is the records' monotonic stamps plus one offset to the
    /// Unix clock measured now.
    pub fn start(
        cfg: RecorderConfig,
        metadata: Metadata,
    ) -> Result<(Recorder, RecorderTaps), RecordError> {
        Self::start_with_live(cfg, metadata, None)
    }

    /// [`start`](Self::start), every message also published to `live` (the
    /// live view); with `cfg.target` [`Target::LiveOnly`] nothing is written
    /// to disk.
    pub fn start_with_live(
        cfg: RecorderConfig,
        metadata: Metadata,
        live: Option<super::LiveFeed>,
    ) -> Result<(Recorder, RecorderTaps), RecordError> {
        check_target(&cfg.target, cfg.overwrite)?;
        let (cycle_tx, cycles) = rtrb::RingBuffer::new(CYCLE_RING);
        let (sample_tx, samples) = rtrb::RingBuffer::new(SAMPLE_RING);
        let (event_tx, events) = event_ring(EVENT_RING);
        let cycle_dropped = Arc::new(AtomicU64::new(0));
        let shared = Arc::new(Shared::new(cycle_dropped.clone(), event_tx.drop_counter()));
        let offset = i128::from(clock::unix_now().as_ns()) - i128::from(clock::now().as_ns());
        let mut sessions = Sessions::new(cfg, metadata, offset, shared.clone()).with_live(live);
        let stop = Shutdown::new();
        let flag = stop.clone();
        let mut feeds = Feeds {
            cycles,
            samples,
            events,
        };
        // Subscribed here, so warnings from the start-up on are kept.
        let control_logs = ControlLogSubscription::new();
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                loop {
                    let stopping = flag.is_stopped();
                    drain(&mut feeds, &mut sessions);
                    let lost = control_logs.drain(|l| sessions.on_control_log(l));
                    sessions.note_control_logs_dropped(lost);
                    sessions.tick(clock::now());
                    if stopping {
                        break;
                    }
                    std::thread::park_timeout(DRAIN_PERIOD);
                }
                sessions.finish()
            })
            .map_err(RecordError::Thread)?;
        Ok((
            Recorder {
                thread: Some(thread),
                stop,
                shared,
            },
            RecorderTaps {
                cycle_records: (cycle_tx, cycle_dropped),
                sensor_records: sample_tx,
                events: event_tx,
            },
        ))
    }

    /// What the recorder did so far (files, bytes, messages, drops, errors).
    pub fn stats(&self) -> RecorderStats {
        self.shared.snapshot()
    }

    /// The sensor ring's drop count (the sensor task counts it in its health
    /// snapshot, `recorder_dropped`): recorded from now on.
    pub fn set_sensor_dropped(&self, dropped: u64) {
        self.shared
            .sample_dropped
            .fetch_max(dropped, Ordering::Relaxed);
    }

    /// Drains what is queued, closes the open file with its summary and
    /// returns the final stats. Call after the gateway stopped.
    pub fn stop(mut self) -> Result<RecorderStats, RecordError> {
        self.join()
    }

    fn join(&mut self) -> Result<RecorderStats, RecordError> {
        self.stop.stop(Reason::Requested);
        match self.thread.take() {
            Some(t) => {
                t.thread().unpark();
                t.join().map_err(|_| RecordError::Panicked)
            }
            None => Ok(self.shared.snapshot()),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.join();
    }
}

/// Everything queued, oldest kind first: cycle records open files, samples
/// and events go into the file open then.
fn drain(feeds: &mut Feeds, sessions: &mut Sessions) {
    while let Ok(r) = feeds.cycles.pop() {
        sessions.on_cycle(&r);
    }
    while let Ok(s) = feeds.samples.pop() {
        sessions.on_sample(&s);
    }
    while let Some(e) = feeds.events.pop() {
        sessions.on_event(&e);
    }
}

/// The recorder of a lockstep run, written synchronously by the driver:
/// `log_time` is the start time plus the run's simulated monotonic time, so
/// a simulated run opens like a real one.
pub struct LockstepRecorder {
    sessions: Sessions,
}

impl LockstepRecorder {
    /// Checks the target; `start_unix_ns` is the run's time zero.
    pub fn create(
        cfg: RecorderConfig,
        metadata: Metadata,
        start_unix_ns: UnixNs,
    ) -> Result<Self, RecordError> {
        check_target(&cfg.target, cfg.overwrite)?;
        let shared = Arc::new(Shared::new(
            Arc::new(AtomicU64::new(0)),
            Arc::new(AtomicU64::new(0)),
        ));
        Ok(Self {
            sessions: Sessions::new(cfg, metadata, i128::from(start_unix_ns.as_ns()), shared),
        })
    }

    /// Closes the file with its summary; the first write error, if any.
    pub fn finish(mut self) -> Result<RecorderStats, RecordError> {
        let stats = self.sessions.finish();
        match self.sessions.take_error() {
            Some(e) => Err(e),
            None => Ok(stats),
        }
    }
}

impl RecordSink for LockstepRecorder {
    fn cycle(&mut self, record: &CycleRecord) {
        self.sessions.on_cycle(record);
        self.sessions.tick(record.rx_ns);
    }

    fn sample(&mut self, sample: &SampleRecord) {
        self.sessions.on_sample(sample);
    }

    fn event(&mut self, event: &GatewayEvent) {
        self.sessions.on_event(event);
    }
}
