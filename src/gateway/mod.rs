//! Everything that touches the outside world: sockets, threads, clocks,
//! real-time set-up. The protocol and control work it calls is sans-IO.

pub mod clock;
pub mod ft_emulator;
pub mod ft_probe;
pub mod handover;
pub mod mock_krc;
pub mod peers;
pub mod realtime;
pub mod responder;
pub mod rsi_tcp;
pub mod rsi_udp;
pub mod sensor;
pub mod sensor_source;
pub mod server;
pub mod sim_cell;
pub mod sys;
pub mod turnaround;
