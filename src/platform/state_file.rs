//! The memory-mapped file that carries the cycle's session state across a
//! crash of the process (`cycle::restart` decides what is in it). Opened once
//! at start; afterwards the cycle writes into the mapping in place — no
//! system call, no allocation — and whatever it wrote survives SIGKILL, a
//! panic or the watchdog's SIGABRT. Meant for a tmpfs (`/run`, systemd's
//! `RuntimeDirectory=`): it is gone after a reboot, as it should be.

use std::fs::OpenOptions;
use std::io;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use super::sys::SharedMap;

/// One open state file.
pub struct StateFile {
    path: PathBuf,
    map: SharedMap,
}

impl StateFile {
    /// Opens (or creates, mode 0600) `path` and maps `len` bytes of it. A
    /// shorter file is extended with zeros (an empty record). Refused: a
    /// symbolic link (never followed), anything but a regular file, a file of
    /// another user or one others may write, and a file another process holds
    /// (an exclusive `flock`, kept while this value lives: two gateways never
    /// share one record).
    pub fn open(path: &Path, len: usize) -> io::Result<Self> {
        use std::os::unix::fs::MetadataExt;
        let invalid = |why: &str| io::Error::new(io::ErrorKind::InvalidInput, why.to_string());
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
            .open(path)
            .map_err(|e| {
                if e.raw_os_error() == Some(libc::ELOOP) {
                    invalid("a symbolic link (not followed)")
                } else {
                    e
                }
            })?;
        let meta = file.metadata()?;
        if !meta.is_file() {
            return Err(invalid("not a regular file"));
        }
        if meta.uid() != super::sys::effective_uid() {
            return Err(invalid("owned by another user"));
        }
        if meta.mode() & 0o022 != 0 {
            return Err(invalid("writable by group or others (chmod 600 it)"));
        }
        if !super::sys::try_lock_exclusive(&file)? {
            return Err(io::Error::new(
                io::ErrorKind::WouldBlock,
                "in use by another running gateway",
            ));
        }
        let want = len as u64;
        if meta.len() != want {
            file.set_len(want)?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            map: SharedMap::new(file, len)?,
        })
    }

    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The record's bytes as the previous writer left them.
    pub fn bytes(&self) -> &[u8] {
        self.map.bytes()
    }

    /// The record's bytes, for writing in place.
    pub(crate) fn bytes_mut(&mut self) -> &mut [u8] {
        self.map.bytes_mut()
    }
}

/// Where the state file of a gateway on `protocol` (`"udp"`/`"tcp"`) port
/// `port` goes when `rsi.state_file` is unset: systemd's
/// `$RUNTIME_DIRECTORY` (its first entry), else `/dev/shm`, as
/// `forcegate-<protocol>-<port>.state`; `None` for an ephemeral port or when
/// neither directory exists.
pub(crate) fn default_path(protocol: &str, port: u16) -> Option<PathBuf> {
    if port == 0 {
        return None;
    }
    let dir = std::env::var_os("RUNTIME_DIRECTORY")
        .and_then(|v| {
            v.to_str()
                .and_then(|s| s.split(':').next().map(PathBuf::from))
        })
        .filter(|d| d.is_dir())
        .or_else(|| Some(PathBuf::from("/dev/shm")).filter(|d| d.is_dir()))?;
    Some(dir.join(format!("forcegate-{protocol}-{port}.state")))
}

/// This boot's identity (a hash of `/proc/sys/kernel/random/boot_id`; 0 where
/// it cannot be read): a record written before a reboot is never fresh, even
/// on a file system that survived it.
pub fn boot_id() -> u64 {
    std::fs::read("/proc/sys/kernel/random/boot_id").map_or(0, |b| {
        let lo = crc32fast::hash(&b);
        let mut h = crc32fast::Hasher::new_with_initial(0x9e37_79b9);
        h.update(&b);
        (u64::from(h.finalize()) << 32) | u64::from(lo)
    })
}
