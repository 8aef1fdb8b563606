//! Signal conditioning on the base-frame wrench: a continuous (radial) deadband.
//! The low pass is the crate's one first-order filter,
//! [`crate::signal::filter::FirstOrder`], on whole wrenches.

use nalgebra::Vector3;

use crate::ft::Wrench;

/// Radial deadband on a vector: `|v| ≤ band` gives zero, otherwise `v` is
/// shortened by `band` along its own direction, `v·(|v| − band)/|v|`.
///
/// Shrinking instead of only zeroing keeps the output continuous at the edge
/// (just outside the band the output is just above zero, not a jump to `band`),
/// which a force controller needs: a jump would kick the correction every time
/// noise crosses the threshold. Radial rather than per axis so the result does
/// not depend on the frame it is applied in (the deadband commutes with
/// rotations, so base and tool outputs stay the same physical wrench) and an
/// oblique contact direction is not distorted.
pub fn radial_deadband(v: Vector3<f64>, band: f64) -> Vector3<f64> {
    if band <= 0.0 {
        return v;
    }
    let norm = v.norm();
    if norm <= band {
        Vector3::zeros()
    } else {
        v * ((norm - band) / norm)
    }
}

/// [`radial_deadband`] on the force (band in N) and on the torque (band in N·m).
pub(crate) fn deadband_wrench(w: Wrench, force_band: f64, torque_band: f64) -> Wrench {
    Wrench {
        force: radial_deadband(w.force, force_band),
        torque: radial_deadband(w.torque, torque_band),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadband_zeroes_inside_and_shifts_outside() {
        // |(3, 4, 0)| = 5, band 1 → length 4 in the same direction: (2.4, 3.2, 0).
        let v = radial_deadband(Vector3::new(3.0, 4.0, 0.0), 1.0);
        assert!((v - Vector3::new(2.4, 3.2, 0.0)).norm() < 1e-12);
        assert_eq!(
            radial_deadband(Vector3::new(0.6, 0.0, -0.8), 1.0),
            Vector3::zeros()
        );
        assert_eq!(
            radial_deadband(Vector3::new(0.0, 0.0, 0.5), 1.0),
            Vector3::zeros()
        );
        assert_eq!(radial_deadband(Vector3::new(0.0, 0.0, -3.0), 0.0).z, -3.0);
        let w = deadband_wrench(Wrench::from([0.0, 0.0, 2.5, 0.0, 0.3, 0.0]), 0.5, 0.1);
        assert!((w.force.z - 2.0).abs() < 1e-12 && (w.torque.y - 0.2).abs() < 1e-12);
    }

    #[test]
    fn deadband_is_continuous_across_the_edge() {
        // Lipschitz with constant 1: a step h in the input never moves the
        // output by more than h, in particular not at |x| = band.
        let band = 0.5;
        let h = 1e-4;
        let mut x = -1.0;
        let mut prev = radial_deadband(Vector3::new(0.0, 0.0, x), band).z;
        while x < 1.0 {
            x += h;
            let y = radial_deadband(Vector3::new(0.0, 0.0, x), band).z;
            assert!((y - prev).abs() <= h * (1.0 + 1e-9), "jump at {x}");
            prev = y;
        }
        // Just outside the edge the output is just above zero.
        let y = radial_deadband(Vector3::new(0.5 + 1e-6, 0.0, 0.0), band).x;
        assert!(y > 0.0 && y < 2e-6);
    }
}
