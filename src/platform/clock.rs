//! The one monotonic clock of the process. Sans-IO code receives its readings
//! as `now_ns` arguments; only the gateway's I/O layer calls this.

/// Monotonic nanoseconds (`CLOCK_MONOTONIC`): the same time base in every
/// process of this boot, so a restarted gateway can tell how long ago its
/// predecessor last answered (the state record, `platform::state_file`).
pub fn now_ns() -> u64 {
    super::sys::monotonic_ns()
}

/// Wall-clock Unix-epoch nanoseconds (for recordings' `log_time` only).
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Sleeps until the monotonic deadline `deadline_ns`: a coarse sleep to just
/// before it, then a short spin. Never tokio timers (1.5–2 ms late measured).
pub fn sleep_until(deadline_ns: u64) {
    const SPIN_NS: u64 = 200_000;
    loop {
        let now = now_ns();
        if now >= deadline_ns {
            return;
        }
        let left = deadline_ns - now;
        if left > SPIN_NS {
            std::thread::sleep(std::time::Duration::from_nanos(left - SPIN_NS));
        } else {
            std::hint::spin_loop();
        }
    }
}
