//! The one monotonic clock of the process. Sans-IO code receives its readings
//! as `now` arguments (a [`Mono`]); only the gateway's I/O layer calls this.

use crate::time::{Mono, Nanos, UnixNs};

/// Now on the monotonic clock (`CLOCK_MONOTONIC`): the same time base in
/// every process of this boot, so a restarted gateway can tell how long ago
/// its predecessor last answered (the state record, `platform::state_file`).
pub fn now() -> Mono {
    Mono::from_ns(super::sys::monotonic_ns())
}

/// Now on the wall clock (for recordings' `log_time` only); the epoch if the
/// clock reads before it.
pub fn unix_now() -> UnixNs {
    UnixNs::from_ns(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64),
    )
}

/// Sleeps until the monotonic `deadline`: a coarse sleep to just before it,
/// then a short spin. Never tokio timers (1.5–2 ms late measured).
pub fn sleep_until(deadline: Mono) {
    const SPIN: Nanos = Nanos::from_ns(200_000);
    loop {
        let Some(left) = deadline.checked_since(now()) else {
            return;
        };
        if left == Nanos::ZERO {
            return;
        }
        if left > SPIN {
            std::thread::sleep((left - SPIN).as_duration());
        } else {
            std::hint::spin_loop();
        }
    }
}
