//! Closed-loop models of the paper's force-control laws and pre-flight
//! stability analysis, plus experiment metrics from recorded time series.
//!
//! Sans-IO and allocation-tolerant: this runs before a session (or on
//! recordings after it), never on the per-cycle path.

pub mod adaptive;
pub mod cell;
pub mod critical;
pub mod discrete;
pub mod law_model;
pub mod loops;
pub mod margins;
pub mod metrics;
pub mod polynomial;
pub mod preflight;
pub mod report;
pub mod transfer;

pub use cell::CellModel;
pub use critical::{CriticalParam, Side};
pub use loops::LawParams;
pub use preflight::{Preflight, preflight};

use thiserror::Error;

/// The config key of the contact gain `control.adaptive` designs, per law.
pub(crate) fn adaptive_gain_key(law: crate::control::LawKind) -> Option<&'static str> {
    use crate::control::LawKind;
    match law {
        LawKind::Damping => Some("control.damping.d_contact"),
        LawKind::ExplicitI => Some("control.explicit_i.ki_contact"),
        LawKind::Stiffness => Some("control.stiffness.c"),
        _ => None,
    }
}

/// Why an analysis could not be carried out.
#[derive(Debug, Error, PartialEq)]
pub enum AnalysisError {
    /// A parameter was not finite or out of range.
    #[error("analysis: {name} = {} is invalid ({why})", crate::units::value(name, *value))]
    Invalid {
        /// Parameter name (config key where there is one).
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// What is allowed.
        why: &'static str,
    },
    /// A computed quantity was NaN or infinite.
    #[error("analysis: non-finite {what}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
    },
    /// Roots of the zero polynomial were asked for.
    #[error("analysis: the characteristic polynomial is identically zero")]
    ZeroPolynomial,
    /// The Schur decomposition of the companion matrix did not converge.
    #[error("analysis: root finding did not converge for a degree-{degree} polynomial")]
    RootsDidNotConverge {
        /// Degree of the polynomial.
        degree: usize,
    },
    /// The control section itself is invalid (the same check the controller runs).
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
    /// A plot file could not be written.
    #[error("analysis: cannot write {path}: {why}")]
    Write {
        /// File or directory.
        path: String,
        /// The I/O error.
        why: String,
    },
    /// The model cannot represent this combination.
    #[error("analysis: unsupported: {what}")]
    Unsupported {
        /// What is not supported.
        what: &'static str,
    },
}
