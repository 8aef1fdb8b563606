//! Best-effort real-time set-up of the cycle thread: SCHED_FIFO, mlockall,
//! CPU pinning. CI and developer machines usually refuse some of it; that is
//! reported once and the gateway runs on.

use crate::config::RealtimeSection;
use crate::platform::sys;

/// Applies what it can; returns one human-readable warning per refusal.
pub fn apply(rt: &RealtimeSection) -> Vec<String> {
    let mut warnings = Vec::new();
    if rt.lock_memory {
        if let Err(e) = sys::lock_memory() {
            warnings.push(format!("mlockall refused ({e}); page faults may delay cycles (grant CAP_IPC_LOCK or LimitMEMLOCK=infinity)"));
        }
    }
    if rt.fifo_priority > 0 {
        if let Err(e) = sys::set_fifo(rt.fifo_priority) {
            warnings.push(format!(
                "SCHED_FIFO {} refused ({e}); the RSI thread runs at normal priority (grant CAP_SYS_NICE or LimitRTPRIO)",
                rt.fifo_priority
            ));
        }
    }
    if let Some(cpu) = rt.cpu {
        if let Err(e) = sys::pin_to_cpu(cpu) {
            warnings.push(format!("pinning the RSI thread to CPU {cpu} refused ({e})"));
        }
    }
    warnings
}
