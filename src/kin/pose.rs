//! KUKA's Cartesian pose convention (`RIst`, `RSol`, `RKorr`, `$POS`): X Y Z in mm
//! and A B C in degrees.
//!
//! A, B, C are intrinsic Z-Y'-X'' Euler angles: rotate by A about Z, then by B
//! about the *new* Y, then by C about the *newest* X. The resulting matrix
//!
//! ```text
//! R = Rz(A) · Ry(B) · Rx(C)
//!
//!     ⎡ cA·cB   cA·sB·sC − sA·cC   cA·sB·cC + sA·sC ⎤
//!   = ⎢ sA·cB   sA·sB·sC + cA·cC   sA·sB·cC − cA·sC ⎥
//!     ⎣ −sB     cB·sC              cB·cC            ⎦
//! ```
//!
//! maps vectors written in the child (tool) frame into the parent (base) frame:
//! `v_base = R · v_tool`. Its columns are the tool axes seen from the base.
//!
//! Worked examples (read them off the columns):
//! - A = 90°, B = C = 0: `R = [[0,−1,0],[1,0,0],[0,0,1]]`, so tool x → base +y,
//!   tool y → base −x, tool z stays base z.
//! - B = 90°, A = C = 0: `R = [[0,0,1],[0,1,0],[−1,0,0]]`, so tool x → base −z
//!   (the tool's x axis points down) and tool z → base +x.
//! - C = 180°, A = B = 0: `R = diag(1, −1, −1)`, the usual "tool pointing down"
//!   orientation: tool z → base −z.
//! - A = 90°, B = 90°, C = 0: `R = [[0,−1,0],[0,0,1],[−1,0,0]]`: tool x → base −z,
//!   tool y → base −x, tool z → base +y.
//!
//! The order matters (rotations do not commute): A is applied first about the
//! parent's Z, which is why Rz stands leftmost in the product.

use std::cell::Cell;

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// Below this `cos B` the pose is treated as gimbal-locked (B = ±90°), where A
/// and C rotate about the same axis and only A ∓ C is defined. At `cos B` = 1e-9
/// the regular formulas would still be accurate to ~1e-7 rad, so the switch
/// costs nothing measurable; below it they degrade towards noise.
const GIMBAL_COS_B: f64 = 1e-9;

/// The rotation of KUKA angles A, B, C (degrees): `Rz(A)·Ry(B)·Rx(C)`, mapping
/// tool-frame vectors into the base frame (see the module docs for examples).
///
/// Any finite angles are accepted (no range restriction); non-finite angles give
/// a non-finite matrix, so callers check their inputs first.
pub fn rotation_from_abc(a_deg: f64, b_deg: f64, c_deg: f64) -> Rotation3<f64> {
    let (sa, ca) = a_deg.to_radians().sin_cos();
    let (sb, cb) = b_deg.to_radians().sin_cos();
    let (sc, cc) = c_deg.to_radians().sin_cos();
    // Written out instead of multiplying three axis rotations: one place to
    // compare against the matrix in the module docs, and no rounding from
    // re-orthogonalisation.
    Rotation3::from_matrix_unchecked(Matrix3::new(
        ca * cb,
        ca * sb * sc - sa * cc,
        ca * sb * cc + sa * sc,
        sa * cb,
        sa * sb * sc + ca * cc,
        sa * sb * cc - ca * sc,
        -sb,
        cb * sc,
        cb * cc,
    ))
}

/// [`rotation_from_abc`] with its last two results kept: a tool's orientation
/// rarely changes between two cycles, and three `sin_cos` per call are a visible
/// share of a lockstep cycle. Two, because one holder may ask for two
/// orientations every cycle (the simulated sensor: the configured `fixed_abc`
/// for the contact force and the robot's A B C for the load's weight), which
/// would miss a single entry every time. Exact: a hit needs the same bits, and
/// returns what the computation gave for them.
#[derive(Debug, Clone)]
pub struct AbcRotation {
    /// The bits of each entry's A B C (`None`: empty) and its rotation.
    keys: [Cell<Option<[u64; 3]>>; 2],
    rotations: [Cell<Rotation3<f64>>; 2],
    /// The entry used last (the other one is replaced on a miss).
    newest: Cell<usize>,
}

impl Default for AbcRotation {
    fn default() -> Self {
        Self {
            keys: [Cell::new(None), Cell::new(None)],
            rotations: [
                Cell::new(Rotation3::identity()),
                Cell::new(Rotation3::identity()),
            ],
            newest: Cell::new(0),
        }
    }
}

/// A cache, not state: two are always equal (what holds it compares by its state).
impl PartialEq for AbcRotation {
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}

impl AbcRotation {
    /// `Rz(A)·Ry(B)·Rx(C)` of `abc_deg`.
    pub fn get(&self, abc_deg: [f64; 3]) -> Rotation3<f64> {
        let key = abc_deg.map(f64::to_bits);
        let newest = self.newest.get() & 1;
        for i in [newest, newest ^ 1] {
            if self.keys[i].get() == Some(key) {
                self.newest.set(i);
                return self.rotations[i].get();
            }
        }
        let [a, b, c] = abc_deg;
        let r = rotation_from_abc(a, b, c);
        let older = newest ^ 1;
        self.keys[older].set(Some(key));
        self.rotations[older].set(r);
        self.newest.set(older);
        r
    }
}

/// KUKA angles `[A, B, C]` (degrees) of a rotation: the inverse of
/// [`rotation_from_abc`].
///
/// Ranges: A, C in (−180°, 180°], B in [−90°, 90°]. At gimbal lock (B = ±90°,
/// where only A − C (B = +90°) or A + C (B = −90°) is determined) the result is
/// made deterministic by choosing C = 0 and putting the whole rotation into A,
/// e.g. (A, B, C) = (30°, 90°, 20°) comes back as (10°, 90°, 0°) and
/// (30°, −90°, 20°) as (50°, −90°, 0°).
pub fn abc_from_rotation(r: &Rotation3<f64>) -> [f64; 3] {
    let m = r.matrix();
    let (r00, r01, r10, r11) = (m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
    let (r20, r21, r22) = (m[(2, 0)], m[(2, 1)], m[(2, 2)]);
    let cos_b = r00.hypot(r10);
    if cos_b < GIMBAL_COS_B {
        // With C = 0 both locks reduce to r01 = −sin A, r11 = cos A.
        let b = if -r20 > 0.0 { 90.0 } else { -90.0 };
        let a = (-r01).atan2(r11).to_degrees();
        [half_open(a), b, 0.0]
    } else {
        let b = (-r20).atan2(cos_b).to_degrees();
        let a = r10.atan2(r00).to_degrees();
        let c = r21.atan2(r22).to_degrees();
        [half_open(a), b, half_open(c)]
    }
}

/// Maps −180° (what `atan2(−0.0, −1)` gives) to +180° so the range is (−180, 180].
fn half_open(deg: f64) -> f64 {
    if deg <= -180.0 { deg + 360.0 } else { deg }
}

/// A KUKA Cartesian pose: position X Y Z (mm) of the child frame's origin in the
/// parent frame and its orientation A B C (deg), as in `RIst`, `RSol` and `$POS`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// mm
    pub x: f64,
    /// mm
    pub y: f64,
    /// mm
    pub z: f64,
    /// deg, about Z (applied first)
    pub a: f64,
    /// deg, about the new Y
    pub b: f64,
    /// deg, about the newest X
    pub c: f64,
}

impl Pose {
    /// A pose from a position `[x, y, z]` (mm) and angles `[a, b, c]` (deg).
    pub const fn new(xyz_mm: [f64; 3], abc_deg: [f64; 3]) -> Self {
        let [x, y, z] = xyz_mm;
        let [a, b, c] = abc_deg;
        Pose { x, y, z, a, b, c }
    }

    /// The pose of a frame given its rotation (child → parent) and origin (mm).
    pub(crate) fn from_rotation(xyz_mm: Vector3<f64>, r: &Rotation3<f64>) -> Self {
        Pose::new([xyz_mm.x, xyz_mm.y, xyz_mm.z], abc_from_rotation(r))
    }

    /// The child → parent rotation `Rz(A)·Ry(B)·Rx(C)`.
    pub fn rotation(&self) -> Rotation3<f64> {
        rotation_from_abc(self.a, self.b, self.c)
    }

    /// The origin of the child frame in the parent frame, mm.
    #[cfg(test)]
    pub(crate) fn translation_mm(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.z)
    }

    /// `[A, B, C]` in degrees.
    pub const fn abc(&self) -> [f64; 3] {
        [self.a, self.b, self.c]
    }

    /// True when all six values are finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }

    /// From `[X, Y, Z, A, B, C]` (KUKA's order, as in a telegram), if all are finite.
    pub(crate) fn from_array(v: [f64; 6]) -> Option<Self> {
        let [x, y, z, a, b, c] = v;
        let p = Pose { x, y, z, a, b, c };
        p.is_finite().then_some(p)
    }

    /// As `[X, Y, Z, A, B, C]`.
    pub const fn to_array(self) -> [f64; 6] {
        [self.x, self.y, self.z, self.a, self.b, self.c]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn abc_rotation_cache_returns_the_computed_bits_for_alternating_orientations() {
        let cache = AbcRotation::default();
        let abc = [
            [0.0, 0.0, 180.0],
            [0.0; 3],
            [10.0, -20.0, 30.0],
            [0.0, 0.0, -0.0],
        ];
        // Two orientations in turn (the hits), a third (a miss evicting the
        // older), and -0.0 against 0.0 (different bits: computed, not mixed up).
        for k in [0, 1, 0, 1, 2, 1, 2, 0, 3, 1, 3] {
            let [a, b, c] = abc[k];
            let want = rotation_from_abc(a, b, c);
            let got = cache.get(abc[k]);
            let bits = |r: &Rotation3<f64>| r.matrix().map(f64::to_bits);
            assert_eq!(bits(&got), bits(&want), "orientation {:?}", abc[k]);
        }
    }

    fn assert_matrix(r: &Rotation3<f64>, expected: [[f64; 3]; 3]) {
        let m = r.matrix();
        for (i, row) in expected.iter().enumerate() {
            for (j, want) in row.iter().enumerate() {
                let got = m[(i, j)];
                assert!(
                    (got - want).abs() < 1e-12,
                    "R[{i}][{j}] = {got}, expected {want}\n{m}"
                );
            }
        }
    }

    #[test]
    fn a_90_maps_tool_x_to_base_y() {
        let r = rotation_from_abc(90.0, 0.0, 0.0);
        assert_matrix(&r, [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
        let v = r * Vector3::x();
        assert!((v - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn b_90_maps_tool_x_to_base_minus_z() {
        // Ry(θ) = [[cθ,0,sθ],[0,1,0],[−sθ,0,cθ]] at θ = 90°.
        let r = rotation_from_abc(0.0, 90.0, 0.0);
        assert_matrix(&r, [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]);
        let v = r * Vector3::x();
        assert!((v + Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn c_90_maps_tool_y_to_base_z() {
        // Rx(θ) = [[1,0,0],[0,cθ,−sθ],[0,sθ,cθ]] at θ = 90°.
        let r = rotation_from_abc(0.0, 0.0, 90.0);
        assert_matrix(&r, [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]);
    }

    #[test]
    fn c_180_points_tool_z_down() {
        let r = rotation_from_abc(0.0, 0.0, 180.0);
        assert_matrix(&r, [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]);
    }

    #[test]
    fn a_then_b_is_intrinsic() {
        // Geometric reasoning, not the formula: after A = 90° the new y axis is
        // base −x; B = 90° about base −x sends the new x (base y) to base −z and
        // the z axis to base +y. Tool y stays the intermediate y = base −x.
        let r = rotation_from_abc(90.0, 90.0, 0.0);
        assert_matrix(&r, [[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]]);
    }

    #[test]
    fn general_angles_match_the_product_of_axis_rotations() {
        // Hand-entered elementary rotations at A = 30°, B = 45°, C = 60°.
        let (s30, c30) = (0.5, 3f64.sqrt() / 2.0);
        let (s45, c45) = (2f64.sqrt() / 2.0, 2f64.sqrt() / 2.0);
        let (s60, c60) = (3f64.sqrt() / 2.0, 0.5);
        let rz = Matrix3::new(c30, -s30, 0.0, s30, c30, 0.0, 0.0, 0.0, 1.0);
        let ry = Matrix3::new(c45, 0.0, s45, 0.0, 1.0, 0.0, -s45, 0.0, c45);
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, c60, -s60, 0.0, s60, c60);
        let want = rz * ry * rx;
        let got = rotation_from_abc(30.0, 45.0, 60.0);
        assert!((got.matrix() - want).norm() < 1e-12);
        // One element by hand: R[2][1] = cB·sC = (√2/2)(√3/2) = √6/4.
        assert!((got.matrix()[(2, 1)] - 6f64.sqrt() / 4.0).abs() < 1e-12);
    }

    #[test]
    fn angles_come_back_inside_the_ranges() {
        for &(a, b, c) in &[
            (0.0, 0.0, 0.0),
            (30.0, 45.0, 60.0),
            (-170.0, -89.0, 179.0),
            (180.0, 0.0, 180.0),
            (12.5, 89.9, -45.0),
            (-90.0, -30.0, -120.0),
        ] {
            let back = abc_from_rotation(&rotation_from_abc(a, b, c));
            for (got, want) in back.iter().zip([a, b, c]) {
                assert!((got - want).abs() < 1e-9, "({a},{b},{c}) -> {back:?}");
            }
        }
    }

    #[test]
    fn out_of_range_angles_give_an_equivalent_rotation() {
        // A = 270° is A = −90°; (A, B, C) = (0, 180, 0) is (180, 0, 180).
        let back = abc_from_rotation(&rotation_from_abc(270.0, 0.0, 0.0));
        assert!((back[0] + 90.0).abs() < 1e-9 && back[1].abs() < 1e-9);
        let back = abc_from_rotation(&rotation_from_abc(0.0, 180.0, 0.0));
        assert!((back[0] - 180.0).abs() < 1e-9);
        assert!(back[1].abs() < 1e-9);
        assert!((back[2] - 180.0).abs() < 1e-9);
    }

    #[test]
    fn gimbal_lock_puts_everything_into_a() {
        // B = +90°: only A − C is defined → (30, 90, 20) ≡ (10, 90, 0).
        let back = abc_from_rotation(&rotation_from_abc(30.0, 90.0, 20.0));
        assert!((back[0] - 10.0).abs() < 1e-9, "{back:?}");
        assert_eq!(back[1], 90.0);
        assert_eq!(back[2], 0.0);
        // B = −90°: only A + C is defined → (30, −90, 20) ≡ (50, −90, 0).
        let back = abc_from_rotation(&rotation_from_abc(30.0, -90.0, 20.0));
        assert!((back[0] - 50.0).abs() < 1e-9, "{back:?}");
        assert_eq!(back[1], -90.0);
        assert_eq!(back[2], 0.0);
        // And the rotation is the same one.
        let r1 = rotation_from_abc(30.0, -90.0, 20.0);
        let r2 = rotation_from_abc(back[0], back[1], back[2]);
        assert!((r1.matrix() - r2.matrix()).norm() < 1e-12);
    }

    #[test]
    fn pose_round_trips_through_serde_names() {
        let p: Pose = serde_json::from_str(r#"{"x":1,"y":2,"z":3,"a":90,"b":0,"c":0}"#).unwrap();
        assert_eq!(p, Pose::new([1.0, 2.0, 3.0], [90.0, 0.0, 0.0]));
        assert_eq!(p.translation_mm(), Vector3::new(1.0, 2.0, 3.0));
        assert!((p.rotation() * Vector3::x() - Vector3::y()).norm() < 1e-12);
        let q = Pose::from_rotation(p.translation_mm(), &p.rotation());
        assert!((q.a - 90.0).abs() < 1e-9 && q.b.abs() < 1e-9 && q.c.abs() < 1e-9);
        assert!(serde_json::from_str::<Pose>(r#"{"x":1,"w":2}"#).is_err());
    }
}
