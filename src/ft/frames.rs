//! Moving a wrench between frames: rotation of both vectors, and the change of
//! torque reference point when the frames' origins differ.
//!
//! A wrench measured at the sensor origin and re-expressed about the tool origin
//! gains the moment of the force about the new point:
//! `τ_tool = R·τ_s + p × (R·f_s)`, where `R` maps sensor vectors into the tool
//! frame and `p` is the sensor origin as seen from the tool origin (in tool
//! coordinates). Sign check: a force along −x acting at a point 0.1 m up the
//! z axis turns the frame about −y: `(0,0,0.1) × (−10,0,0) = (0,−1,0)` N·m.

use nalgebra::{Rotation3, Vector3};

use super::Wrench;
use crate::kin::pose::rotation_from_abc;

/// mm → m, because torque is N·m while positions are configured in mm.
const M_PER_MM: f64 = 1e-3;

/// The pose of a child frame in its parent (KUKA convention: origin in mm, A B C
/// in deg), prepared for moving wrenches from child to parent coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchTransform {
    /// Maps child-frame vectors into the parent frame.
    rotation: Rotation3<f64>,
    /// Child origin in the parent frame, m.
    origin_m: Vector3<f64>,
}

impl WrenchTransform {
    /// The identity: child and parent coincide.
    pub fn identity() -> Self {
        WrenchTransform {
            rotation: Rotation3::identity(),
            origin_m: Vector3::zeros(),
        }
    }

    /// From the child origin in the parent frame (mm) and its orientation
    /// `[A, B, C]` (deg) — exactly how a KUKA `$TOOL` or a sensor mounting is written.
    pub(crate) fn from_kuka(origin_mm: [f64; 3], abc_deg: [f64; 3]) -> Self {
        let [x, y, z] = origin_mm;
        let [a, b, c] = abc_deg;
        WrenchTransform {
            rotation: rotation_from_abc(a, b, c),
            origin_m: Vector3::new(x, y, z) * M_PER_MM,
        }
    }

    /// Child → parent rotation.
    pub fn rotation(&self) -> &Rotation3<f64> {
        &self.rotation
    }

    /// Child origin in the parent frame, m.
    pub(crate) fn origin_m(&self) -> Vector3<f64> {
        self.origin_m
    }

    /// A wrench given in the child frame about the child origin, re-expressed in
    /// the parent frame about the parent origin: `f_p = R·f_c`,
    /// `τ_p = R·τ_c + p × f_p`.
    pub(crate) fn to_parent(self, w_child: Wrench) -> Wrench {
        let force = self.rotation * w_child.force;
        let torque = self.rotation * w_child.torque + self.origin_m.cross(&force);
        Wrench { force, torque }
    }
}

/// Rotates both parts of a wrench by `r` without moving the torque's reference
/// point: the same physical wrench about the same point, in other axes.
pub fn rotate_wrench(r: &Rotation3<f64>, w: Wrench) -> Wrench {
    Wrench {
        force: r * w.force,
        torque: r * w.torque,
    }
}

/// Inverse of [`rotate_wrench`]: `rotate_wrench(r⁻¹, w)` without forming r⁻¹
/// (a rotation's inverse is its transpose).
pub(crate) fn unrotate_wrench(r: &Rotation3<f64>, w: Wrench) -> Wrench {
    Wrench {
        force: r.inverse_transform_vector(&w.force),
        torque: r.inverse_transform_vector(&w.torque),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_vec(got: Vector3<f64>, want: [f64; 3]) {
        let want = Vector3::new(want[0], want[1], want[2]);
        assert!((got - want).norm() < 1e-12, "got {got}, expected {want}");
    }

    #[test]
    fn sensor_turned_180_about_z_and_100_mm_up() {
        // R = Rz(180°) = diag(−1, −1, 1); p = (0, 0, 0.1) m.
        let t = WrenchTransform::from_kuka([0.0, 0.0, 100.0], [180.0, 0.0, 0.0]);
        let w = t.to_parent(Wrench::from([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]));
        // f_t = (−1, −2, 3)
        assert_vec(w.force, [-1.0, -2.0, 3.0]);
        // R·τ_s = (−0.1, −0.2, 0.3); p × f_t = (0·3 − 0.1·(−2), 0.1·(−1) − 0·3, 0)
        //       = (0.2, −0.1, 0); sum (0.1, −0.3, 0.3)
        assert_vec(w.torque, [0.1, -0.3, 0.3]);
    }

    #[test]
    fn lever_arm_sign() {
        let t = WrenchTransform::from_kuka([0.0, 0.0, 100.0], [0.0, 0.0, 0.0]);
        let w = t.to_parent(Wrench::from([-10.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert_vec(w.torque, [0.0, -1.0, 0.0]);
    }

    #[test]
    fn rotate_and_unrotate_are_inverse() {
        let r = rotation_from_abc(90.0, 0.0, 0.0);
        let w = Wrench::from([1.0, 0.0, 0.0, 0.0, 2.0, 0.0]);
        let b = rotate_wrench(&r, w);
        assert_vec(b.force, [0.0, 1.0, 0.0]);
        assert_vec(b.torque, [-2.0, 0.0, 0.0]);
        let back = unrotate_wrench(&r, b);
        assert_vec(back.force, [1.0, 0.0, 0.0]);
        assert_vec(back.torque, [0.0, 2.0, 0.0]);
    }
}
