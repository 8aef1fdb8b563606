//! The flight recorder: every run recorded as MCAP (JSON messages with
//! inlined JSON Schemas, Foxglove-readable), and the reader `forcegate
//! report` uses — also on files a crash cut short.
//!
//! - [`Recorder`] (production): a thread of its own, fed by bounded SPSC
//!   rings from the cycle thread (cycle records), the sensor task (every RDT
//!   record) and the control plane's event logger. A full ring drops and
//!   counts; nothing on the cycle side waits, allocates or formats. One file
//!   per RSI session, rotated by size and duration, retention by total size.
//! - [`LockstepRecorder`]: the same files written synchronously by a
//!   lockstep driver (`experiment --record`), with `log_time` from simulated
//!   time.
//! - [`reader`]: a chunk-by-chunk MCAP reader for hostile input: every error
//!   names the file and the byte offset; a torn last chunk is reported as
//!   recovered data, never as a panic.
//! - [`report`](mod@report): a recording's runs, metrics and health.
//! - [`live`]: the live view (`--live`), a Foxglove WebSocket server the
//!   recorder thread feeds the same messages (with or without a file).
//!
//! Time: `log_time` is the acquisition time in Unix-epoch ns — the monotonic
//! stamps of the records plus one offset measured when the recorder starts —
//! and `publish_time` is robot time from the IPOC (the session's first
//! `log_time` plus `cycle_index × cycle`). A chunk is closed and flushed at
//! least every [`FLUSH_PERIOD`], so a SIGKILL loses at most that much.

pub mod control_log;
pub mod file;
pub mod live;
pub mod message;
pub mod reader;
mod recorder;
pub mod report;
pub mod schema;
mod session;
#[cfg(test)]
mod tests;

use std::io;
use std::path::PathBuf;

use thiserror::Error;

pub use live::{LiveError, LiveFeed, LiveServer, LiveStats};
pub use recorder::{LockstepRecorder, Recorder, RecorderTaps, check_dir};
pub use session::{Metadata, RecorderConfig, RecorderStats, Target, VirtualEnvironmentInfo};

/// The longest a message waits in an open chunk before it is flushed to the file.
pub const FLUSH_PERIOD: std::time::Duration = std::time::Duration::from_millis(500);

/// Why recording (or reading a recording) failed.
#[derive(Debug, Error)]
pub enum RecordError {
    /// The record directory cannot be created or written.
    #[error("record directory {dir} is not writable")]
    Dir {
        /// The directory.
        dir: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// A recording file cannot be created.
    #[error("cannot create the recording {path}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// Writing a recording failed (disk full, I/O error).
    #[error("cannot write the recording {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        #[source]
        source: mcap::McapError,
    },
    /// Flushing a finished recording to disk failed.
    #[error("cannot sync the recording {path} to disk")]
    Sync {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// The file being written is gone (its directory was removed).
    #[error("the recording {path} was removed while being written")]
    Vanished {
        /// The file.
        path: PathBuf,
    },
    /// The record directory cannot be listed for retention.
    #[error("cannot list {dir} for retention")]
    Retention {
        /// The directory.
        dir: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// An old recording cannot be deleted.
    #[error("cannot delete the old recording {path}")]
    Delete {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// A write to a file already finished or abandoned (a bug).
    #[error("the recording is already closed")]
    Closed,
    /// The recorder thread could not be started.
    #[error("cannot start the recorder thread")]
    Thread(#[source] io::Error),
    /// The recorder thread panicked (a bug; reported, never silent).
    #[error("the recorder thread panicked")]
    Panicked,
    /// A recording could not be read.
    #[error(transparent)]
    Read(#[from] reader::ReadError),
}
