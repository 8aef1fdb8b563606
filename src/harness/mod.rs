//! Test and commissioning tools around the gateway: the mock KR C2's and the
//! RDT emulator's transports, the simulated cell that joins them, and the
//! `ft-probe` sensor reader. Their protocol and physics logic is sans-IO in
//! `sim`; this module only adds sockets and absolute-deadline pacing. Nothing
//! in the production runtime (`gateway`) depends on it.

pub mod ft_calibration;
pub mod ft_emulator;
pub mod ft_probe;
pub mod mock_krc;
pub mod shared_wrench;
pub mod sim_cell;
