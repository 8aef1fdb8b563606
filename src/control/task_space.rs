//! Which degrees of freedom are force controlled and how force and correction map to them.

use nalgebra::Vector3;

/// Contact direction (the paper's 1-D view) or a per-axis selection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskSpace {
    /// One axis along the unit vector n (base frame): F = −(reaction·n) (the cycle passes it
    /// as `contact_force`), X = actual_offset·n, and RKorr = ΔX·n.
    Contact(Vector3<f64>),
    /// Per-axis X Y Z A B C: axis i's pressing force is −reaction_i, its correction ΔX_i;
    /// unselected axes get zero correction.
    Axes([bool; 6]),
}

impl TaskSpace {
    /// The task space a control section selects (`control.axes`, else n).
    pub(crate) fn from_config(cfg: &super::ControlConfig) -> Self {
        match cfg.axes {
            Some(sel) => TaskSpace::Axes(sel),
            None => TaskSpace::Contact(Vector3::from(cfg.contact_direction)),
        }
    }
}
