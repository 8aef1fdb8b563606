//! The direction the identification measures along: the contact direction n,
//! or the first force-controlled axis.

use crate::control::{ControlConfig, TaskSpace};

/// The unit direction a control section presses along, as six weights X..C.
pub fn direction(cfg: &ControlConfig) -> [f64; 6] {
    match TaskSpace::from_config(cfg) {
        TaskSpace::Contact(n) => [n[0], n[1], n[2], 0.0, 0.0, 0.0],
        TaskSpace::Axes(sel) => {
            let mut w = [0.0; 6];
            if let Some(k) = sel.iter().position(|s| *s)
                && let Some(slot) = w.get_mut(k)
            {
                *slot = 1.0;
            }
            w
        }
    }
}
