//! What one force-controlled degree of freedom sees each cycle (the paper's 1-D view).

/// Per-axis input of a law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisInput {
    /// Pressing force F ≥ 0 along the axis, N (or N·m).
    pub force: f64,
    /// Actual position X along the axis relative to the pose at start, mm (or deg).
    pub position: f64,
    /// The law's setpoint: X_d (mm), Ẋ_d (mm/s) or F_d (N).
    pub setpoint: f64,
    /// Contact state from the hysteresis detector.
    pub in_contact: bool,
    /// Cycle time, s.
    pub dt: f64,
}
