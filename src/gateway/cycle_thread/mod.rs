//! The cycle thread's transports: the RSI sockets (`rsi_udp`, `rsi_tcp`), what
//! the endpoint reads and writes through (`cycle_io`), the stop signal and
//! heartbeat (`stop`), the restart-state file (`restart_state`) and the
//! real-time set-up (`realtime`).

pub mod cycle_io;
pub mod realtime;
pub mod restart_state;
pub mod rsi_tcp;
pub mod rsi_udp;
pub mod stop;
