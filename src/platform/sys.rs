//! The only `unsafe` in forcegate: thin wrappers over libc for readiness
//! polling and best-effort real-time treatment of the cycle thread. The crate
//! denies `unsafe_code` (Cargo.toml `[lints]`); this module alone allows it.

#![allow(unsafe_code)]

use std::io;
use std::os::fd::RawFd;

/// Waits until any of `fds` is readable or `timeout_ms` passes; returns which
/// are readable (by index) as a bit mask (at most 64 descriptors).
pub(crate) fn poll_readable(fds: &[RawFd], timeout_ms: i32) -> io::Result<u64> {
    let mut pfds = [libc::pollfd {
        fd: -1,
        events: 0,
        revents: 0,
    }; 8];
    let n = fds.len().min(pfds.len());
    for (p, &fd) in pfds.iter_mut().zip(fds) {
        *p = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
    }
    // SAFETY: `pfds` is a valid array of `n` initialised pollfd structs that
    // lives across the call; poll only writes their `revents` fields.
    let rc = unsafe { libc::poll(pfds.as_mut_ptr(), n as libc::nfds_t, timeout_ms) };
    if rc < 0 {
        let e = io::Error::last_os_error();
        return if e.kind() == io::ErrorKind::Interrupted {
            Ok(0)
        } else {
            Err(e)
        };
    }
    let mut mask = 0u64;
    for (i, p) in pfds[..n].iter().enumerate() {
        if p.revents & (libc::POLLIN | libc::POLLERR | libc::POLLHUP) != 0 {
            mask |= 1 << i;
        }
    }
    Ok(mask)
}

/// Switches the calling thread to SCHED_FIFO at `priority`.
pub(crate) fn set_fifo(priority: u8) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: pthread_self is always valid for the calling thread and
    // `param` is a valid sched_param.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::from_raw_os_error(rc))
    }
}

/// Locks current and future pages in RAM (no page faults on the cycle path).
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: mlockall takes flags only and has no memory-safety preconditions.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Pins the calling thread to one CPU.
pub(crate) fn pin_to_cpu(cpu: usize) -> io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("cpu {cpu} out of range"),
        ));
    }
    // SAFETY: cpu_set_t is plain data; zeroed is its empty set; CPU_SET is
    // called with an index checked against CPU_SETSIZE above.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Restores the default SIGPIPE action, so `forcegate … | head` ends quietly
/// like any Unix tool instead of panicking in `println!` (Rust ignores
/// SIGPIPE by default). Called once at start, before any thread exists.
pub fn default_sigpipe() {
    // SAFETY: installing SIG_DFL for SIGPIPE has no memory-safety
    // preconditions; it runs before other threads are spawned.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Registers `socket` with the current tokio runtime for **read** readiness
/// only (a socket registered for writable edges too wakes the task once more
/// after every reply it sends).
pub fn register_readable(
    socket: std::net::UdpSocket,
) -> io::Result<tokio::io::unix::AsyncFd<std::net::UdpSocket>> {
    // SAFETY: the `UdpSocket` owns its file descriptor, and `AsyncFd` owns the
    // socket: the descriptor stays open and is not replaced while registered
    // (it is deregistered when the `AsyncFd` drops, before the socket closes).
    unsafe {
        tokio::io::unix::AsyncFd::register_with_interest(socket, tokio::io::Interest::READABLE)
    }
    .map_err(io::Error::from)
}

/// `CLOCK_MONOTONIC` in ns: one time base for every process on this boot
/// (a restarted gateway compares its readings with its predecessor's state
/// record). Read through the vDSO: no system call.
pub(crate) fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec on the stack for the duration of the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// A file mapped read-write and shared (`MAP_SHARED`): stores into it reach
/// the page cache at once, so they outlive the process — a SIGKILL, a panic
/// or the watchdog's SIGABRT loses nothing already written. On a tmpfs it
/// never touches a disk.
pub struct SharedMap {
    ptr: *mut u8,
    len: usize,
    _file: std::fs::File,
}

// SAFETY: the mapping is owned by this value alone (no aliasing `&mut`), and
// moving it between threads moves that ownership.
unsafe impl Send for SharedMap {}

impl SharedMap {
    /// Maps the first `len` bytes of `file` (which must be at least that long).
    pub fn new(file: std::fs::File, len: usize) -> io::Result<Self> {
        use std::os::fd::AsRawFd;
        if len == 0 {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "empty mapping"));
        }
        // SAFETY: a fresh mapping of a valid descriptor; the kernel chooses the
        // address; the result is checked for MAP_FAILED before use.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(io::Error::last_os_error());
        }
        Ok(Self {
            ptr: ptr.cast(),
            len,
            _file: file,
        })
    }

    /// The mapped bytes.
    pub fn bytes(&self) -> &[u8] {
        // SAFETY: `ptr` points to `len` mapped, readable bytes for the life of self.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }

    /// The mapped bytes, writable.
    pub(crate) fn bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: `ptr` points to `len` mapped, writable bytes for the life of
        // self, and `&mut self` guarantees no other reference into them.
        unsafe { std::slice::from_raw_parts_mut(self.ptr, self.len) }
    }
}

impl Drop for SharedMap {
    fn drop(&mut self) {
        // SAFETY: unmaps exactly the region mapped in `new`, once.
        unsafe {
            libc::munmap(self.ptr.cast(), self.len);
        }
    }
}

/// Takes an exclusive advisory lock on `file` without waiting (`flock`):
/// `Ok(false)` when another process holds it. Released when the file closes
/// (also when the process dies).
pub(crate) fn try_lock_exclusive(file: &std::fs::File) -> io::Result<bool> {
    use std::os::fd::AsRawFd;
    // SAFETY: flock on a descriptor the File owns for the duration of the call.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc == 0 {
        return Ok(true);
    }
    let e = io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

/// The effective user id of the process.
pub(crate) fn effective_uid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}
