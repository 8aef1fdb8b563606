//! The six-axis wrench (force N, torque N·m) every stage of the F/T path passes on.

use core::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

use nalgebra::Vector3;

/// A force (N) and a torque (N·m), both expressed in one frame and the torque
/// taken about that frame's origin.
///
/// Which frame is a property of where the value sits in the pipeline (sensor,
/// tool or base); the type does not carry it, so functions name it instead.
/// `Copy` and stack-only so the per-cycle path never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// Force in N.
    pub force: Vector3<f64>,
    /// Torque in N·m.
    pub torque: Vector3<f64>,
}

impl Wrench {
    /// The zero wrench (usable in `const` contexts).
    pub const ZERO: Wrench = Wrench {
        force: Vector3::new(0.0, 0.0, 0.0),
        torque: Vector3::new(0.0, 0.0, 0.0),
    };

    /// A wrench from its force (N) and torque (N·m) vectors.
    pub const fn new(force: Vector3<f64>, torque: Vector3<f64>) -> Self {
        Wrench { force, torque }
    }

    /// A wrench from `[Fx, Fy, Fz]` (N) and `[Tx, Ty, Tz]` (N·m).
    pub const fn from_arrays(force: [f64; 3], torque: [f64; 3]) -> Self {
        let [fx, fy, fz] = force;
        let [tx, ty, tz] = torque;
        Wrench {
            force: Vector3::new(fx, fy, fz),
            torque: Vector3::new(tx, ty, tz),
        }
    }

    /// `[Fx, Fy, Fz, Tx, Ty, Tz]` in N and N·m (the order RDT and most drivers use).
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.force.x,
            self.force.y,
            self.force.z,
            self.torque.x,
            self.torque.y,
            self.torque.z,
        ]
    }

    /// The wrench scaled by `k` (both parts).
    pub fn scale(&self, k: f64) -> Self {
        Wrench {
            force: self.force * k,
            torque: self.torque * k,
        }
    }

    /// True when all six components are finite (no NaN, no ±∞).
    pub fn is_finite(&self) -> bool {
        self.force
            .iter()
            .chain(self.torque.iter())
            .all(|v| v.is_finite())
    }
}

impl From<[f64; 6]> for Wrench {
    /// From `[Fx, Fy, Fz, Tx, Ty, Tz]` in N and N·m.
    fn from(a: [f64; 6]) -> Self {
        let [fx, fy, fz, tx, ty, tz] = a;
        Wrench::from_arrays([fx, fy, fz], [tx, ty, tz])
    }
}

impl From<Wrench> for [f64; 6] {
    fn from(w: Wrench) -> Self {
        w.to_array()
    }
}

impl Add for Wrench {
    type Output = Wrench;
    fn add(self, rhs: Wrench) -> Wrench {
        Wrench {
            force: self.force + rhs.force,
            torque: self.torque + rhs.torque,
        }
    }
}

impl Sub for Wrench {
    type Output = Wrench;
    fn sub(self, rhs: Wrench) -> Wrench {
        Wrench {
            force: self.force - rhs.force,
            torque: self.torque - rhs.torque,
        }
    }
}

impl Neg for Wrench {
    type Output = Wrench;
    fn neg(self) -> Wrench {
        Wrench {
            force: -self.force,
            torque: -self.torque,
        }
    }
}

impl Mul<f64> for Wrench {
    type Output = Wrench;
    fn mul(self, k: f64) -> Wrench {
        self.scale(k)
    }
}

impl AddAssign for Wrench {
    fn add_assign(&mut self, rhs: Wrench) {
        *self = *self + rhs;
    }
}

impl SubAssign for Wrench {
    fn sub_assign(&mut self, rhs: Wrench) {
        *self = *self - rhs;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_round_trip_keeps_rdt_order() {
        let w = Wrench::from([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(w.force, Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(w.torque, Vector3::new(4.0, 5.0, 6.0));
        assert_eq!(w.to_array(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let a: [f64; 6] = w.into();
        assert_eq!(a, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn arithmetic_is_componentwise() {
        let a = Wrench::from([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let b = Wrench::from([0.5, 0.5, 0.5, 1.0, 1.0, 1.0]);
        assert_eq!((a + b).to_array(), [1.5, 2.5, 3.5, 5.0, 6.0, 7.0]);
        assert_eq!((a - b).to_array(), [0.5, 1.5, 2.5, 3.0, 4.0, 5.0]);
        assert_eq!((a * 2.0).to_array(), [2.0, 4.0, 6.0, 8.0, 10.0, 12.0]);
        assert_eq!((-b).to_array(), [-0.5, -0.5, -0.5, -1.0, -1.0, -1.0]);
        assert_eq!(Wrench::ZERO, Wrench::default());
    }

    #[test]
    fn non_finite_components_are_detected() {
        assert!(Wrench::from([1.0; 6]).is_finite());
        assert!(!Wrench::from([1.0, 2.0, f64::NAN, 0.0, 0.0, 0.0]).is_finite());
        assert!(!Wrench::from([0.0, 0.0, 0.0, 0.0, f64::INFINITY, 0.0]).is_finite());
    }
}
