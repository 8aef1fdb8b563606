//! The signal blocks every layer above shares: the first-order filter
//! ([`filter::FirstOrder`], on numbers and on whole wrenches) and the exact
//! zero-order-hold discretisation of `e^{−sT_d}/(1 + T·s)` ([`zoh::Zoh`]).
//! Plain arithmetic: no clock, no allocation, no import of the crate.

pub mod filter;
pub mod zoh;
