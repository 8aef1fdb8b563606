//! The contact environment of the paper (eq. 10): a spring surface along the
//! contact direction `n`, `F = c_E·(X − X_E)` for `X > X_E`, else 0, with
//! an optional damper (`F += d_E·Ẋ` while in contact, never pulling: F ≥ 0).
//!
//! `X` is the tool position along `n` measured from the pose at RSI start, so
//! `surface = 0` means "in contact at start" and `surface = 5` means the
//! surface is 5 mm ahead along `n`. Sans-IO; `dt` comes in.
//!
//! Moving surfaces (issue 18): `X_E` may depend on where the tool is across
//! `n` — a [`Profile`] gives the surface's height `h` towards the tool (against
//! `n`) as a function of the tangential position `u` along `along` (projected
//! perpendicular to `n`) and `w` across it (`n × along`), both measured from
//! the world's first start pose: `X_E = surface − h(u, w)`. Friction `μ` adds a
//! tangential force `μ·F` on the tool opposing its tangential motion; the
//! force along `n` is unchanged. The default (`flat`, `μ = 0`) is the paper's
//! spring exactly.

use serde::{Deserialize, Serialize};

/// The surface's shape across `n`: its height `h(u, w)` towards the tool, mm
/// (`[environment.profile]`, `kind = "…"`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Profile {
    /// `h = 0`: the paper's surface.
    #[default]
    Flat,
    /// A plane: rising by `slope` (deg, > 0 rises towards the tool) along `u`
    /// and by `tilt` (deg) along `w`.
    Plane {
        /// Rise along the path direction, deg.
        #[serde(default)]
        slope: f64,
        /// Rise across it, deg.
        #[serde(default)]
        tilt: f64,
    },
    /// A cylinder whose axis is along `w`: its crest (`h = 0`) at `u = crest`,
    /// falling away as `√(R² − (u − crest)²) − R`; no surface beyond `|u − crest| ≥ R`.
    Cylinder {
        /// `u` of the crest, mm.
        crest: f64,
        /// Radius, mm.
        radius: f64,
    },
    /// `h = amplitude·sin(2π·u/wavelength + phase)`.
    Sinusoid {
        /// Amplitude, mm.
        amplitude: f64,
        /// Wavelength along `u`, mm.
        wavelength: f64,
        /// Phase, deg.
        #[serde(default)]
        phase: f64,
    },
    /// `h = height` for `u ≥ at`, else 0.
    Step {
        /// `u` of the step, mm.
        at: f64,
        /// Height of the step towards the tool, mm.
        height: f64,
    },
}

impl Profile {
    /// Height towards the tool at tangential position `(u, w)`, mm; `None`
    /// where there is no surface (beside a cylinder).
    pub fn height(&self, u: f64, w: f64) -> Option<f64> {
        match *self {
            Profile::Flat => Some(0.0),
            Profile::Plane { slope, tilt } => {
                Some(u * slope.to_radians().tan() + w * tilt.to_radians().tan())
            }
            Profile::Cylinder { crest, radius } => {
                let d = u - crest;
                let q = radius * radius - d * d;
                (q > 0.0).then(|| q.sqrt() - radius)
            }
            Profile::Sinusoid {
                amplitude,
                wavelength,
                phase,
            } => Some(
                amplitude * (std::f64::consts::TAU * u / wavelength + phase.to_radians()).sin(),
            ),
            Profile::Step { at, height } => Some(if u >= at { height } else { 0.0 }),
        }
    }

    /// The height's gradient `(∂h/∂u, ∂h/∂w)` at `(u, w)`: exact for a plane
    /// (and flat, a step), a central difference over ±0.01 mm otherwise (the
    /// local tangent plane a flat tool face meets); `None` where there is no
    /// surface.
    pub fn gradient(&self, u: f64, w: f64) -> Option<(f64, f64)> {
        match *self {
            Profile::Flat | Profile::Step { .. } => Some((0.0, 0.0)),
            Profile::Plane { slope, tilt } => {
                Some((slope.to_radians().tan(), tilt.to_radians().tan()))
            }
            _ => {
                const H: f64 = 0.01;
                let du = (self.height(u + H, w)? - self.height(u - H, w)?) / (2.0 * H);
                let dw = (self.height(u, w + H)? - self.height(u, w - H)?) / (2.0 * H);
                Some((du, dw))
            }
        }
    }

    /// The checks of the profile's parameters, each under its own key
    /// (`environment.profile.<name>`): finite, slopes within ±80°, lengths within
    /// ±100 m, radius and wavelength > 0 and ≤ 1 km, heights and amplitudes within
    /// ±1 m (a finite 1e308 made the force infinite).
    pub fn check(&self, f: &mut crate::config::Findings) {
        // `positive`: the value must also be > 0 (a radius, a wavelength).
        let mut bound = |name: &str, v: f64, max: f64, positive: bool, rule: &str| {
            let ok = v.is_finite() && v.abs() <= max && (!positive || v > 0.0);
            f.require(&format!("environment.profile.{name}"), v, ok, rule);
        };
        match *self {
            Profile::Flat => {}
            Profile::Plane { slope, tilt } => {
                bound("slope", slope, 80.0, false, "must be within ±80°");
                bound("tilt", tilt, 80.0, false, "must be within ±80°");
            }
            Profile::Cylinder { crest, radius } => {
                bound("crest", crest, 1e5, false, "must be within ±100000 mm");
                let rule = "must be > 0 mm and ≤ 1000000 mm";
                bound("radius", radius, 1e6, true, rule);
            }
            Profile::Sinusoid {
                amplitude,
                wavelength,
                phase,
            } => {
                bound(
                    "amplitude",
                    amplitude,
                    1000.0,
                    false,
                    "must be within ±1000 mm",
                );
                let rule = "must be > 0 mm and ≤ 1000000 mm";
                bound("wavelength", wavelength, 1e6, true, rule);
                bound("phase", phase, 360.0, false, "must be within ±360°");
            }
            Profile::Step { at, height } => {
                bound("at", at, 1e5, false, "must be within ±100000 mm");
                bound("height", height, 1000.0, false, "must be within ±1000 mm");
            }
        }
    }
}

/// `[environment]` of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentParams {
    /// `c_E`, N/mm (paper: 82 N/mm, including robot and sensor compliance).
    pub stiffness: f64,
    /// `X_E`: surface position along n from the start pose, mm.
    pub surface: f64,
    /// Optional contact damping `d_E`, N·s/mm.
    pub damping: f64,
    /// The surface's shape across `n` (default flat).
    pub profile: Profile,
    /// The direction `u` runs along (base frame; its part perpendicular to `n`
    /// is used), default X.
    pub along: [f64; 3],
    /// Coulomb friction coefficient `μ` (tangential force `μ·F` opposing the
    /// tool's tangential motion).
    pub friction: f64,
}

impl Default for EnvironmentParams {
    fn default() -> Self {
        Self {
            stiffness: crate::analysis::CellModel::PAPER.c_e,
            surface: 0.0,
            damping: 0.0,
            profile: Profile::Flat,
            along: [1.0, 0.0, 0.0],
            friction: 0.0,
        }
    }
}

impl EnvironmentParams {
    /// The checks of the moving-surface keys (`environment.profile`,
    /// `environment.friction`, `environment.along`), for scenarios and virtual
    /// environments alike.
    /// With the pressing direction `n` (a scenario's `control.contact_direction`)
    /// a shaped profile's `along` must not be parallel to it.
    pub fn check_shape(&self, f: &mut crate::config::Findings, n: Option<[f64; 3]>) {
        self.profile.check(f);
        if let Some(n) = n
            && self.profile != Profile::Flat
            && let Some(n) = unit(n)
            && self.along.iter().all(|v| v.is_finite())
        {
            let a = self.along;
            let k = dot(a, n);
            let perp = [a[0] - k * n[0], a[1] - k * n[1], a[2] - k * n[2]];
            f.require(
                "environment.along",
                format!("{:?}", self.along),
                dot(perp, perp).sqrt() > 1e-6 * dot(a, a).sqrt(),
                "must not be parallel to control.contact_direction (the profile runs along its part perpendicular to n)",
            );
        }
        f.require(
            "environment.friction",
            self.friction,
            self.friction.is_finite() && (0.0..=2.0).contains(&self.friction),
            "must be 0..=2 (a friction coefficient)",
        );
        f.require(
            "environment.along",
            format!("{:?}", self.along),
            self.along.iter().all(|v| v.is_finite()),
            "must be finite",
        );
    }
}

/// A flat tool face on the surface: the spring force along `n` and the moment
/// about the face's centre of a disc of radius `r` (mm) whose penetration along
/// `n` is `δ(ρ) = pen + ρ·g` across the face (`pen` at the centre, mm; `g` the
/// in-face gradient, `|g| = slope` ≈ the misalignment angle in rad for small
/// angles).
///
/// Model: an elastic (Winkler) foundation — independent springs along `n`
/// under the face, pressure `p = k·δ` where `δ > 0` (K. L. Johnson, *Contact
/// Mechanics*, Cambridge 1985, the "elastic foundation" model), with
/// `k = c_E/(π r²)` so that the face fully in contact and aligned is the
/// point contact of eq. (10), `F = c_E·pen`. Writing `y = r·s` along `ĝ`, the
/// chord at `s` is `2r√(1−s²)` long, `δ = |g|·r·(a + s)` with `a = pen/(|g|·r)`,
/// and the face touches where `s > −a`:
///
/// - `F = 2k|g|r³ ∫_L^1 (a+s)√(1−s²) ds`, `M = 2k|g|r⁴ ∫_L^1 (a+s)s√(1−s²) ds`,
///   `L = max(−a, −1)`, no contact for `a ≤ −1`;
/// - with `S0 = (s√(1−s²) + asin s)/2`, `S1 = −(1−s²)^{3/2}/3` and
///   `S2 = (asin s − s√(1−s²)(1−2s²))/8` (the primitives of `√(1−s²)`,
///   `s√(1−s²)`, `s²√(1−s²)`): `∫(a+s)√ = a·[S0] + [S1]`,
///   `∫(a+s)s√ = a·[S1] + [S2]`, each `[·]` taken from `L` to 1;
/// - fully in contact (`a ≥ 1`, `L = −1`): `F = c_E·pen` and
///   `M = c_E·r²/4·|g|` (the disc's second moment `π r⁴/4` times `k|g|`);
///   when the tilt lifts one edge (`a < 1`) only the segment `s > −a` carries,
///   `F` and `M` follow the integrals above (edge contact as `a → −1`).
///
/// Returns `(F, M)`: N and N·mm, both ≥ 0; `M` acts to turn the face towards
/// the surface (on the tool: `−M·ĝ × n`).
pub fn face_contact(c_e: f64, pen: f64, slope: f64, r: f64) -> (f64, f64) {
    use std::f64::consts::PI;
    if !(r > 0.0 && slope * r > 1e-12 * pen.abs().max(1e-9)) {
        return ((c_e * pen).max(0.0), 0.0);
    }
    let a = pen / (slope * r);
    if a >= 1.0 {
        return (c_e * pen, c_e * r * r / 4.0 * slope);
    }
    if a <= -1.0 {
        return (0.0, 0.0);
    }
    let l = -a;
    let q = (1.0 - l * l).max(0.0).sqrt();
    let s0 = (PI / 2.0 - (l * q + l.asin())) / 2.0; // S0(1) − S0(L)
    let s1 = q * q * q / 3.0; // S1(1) − S1(L)
    let s2 = (PI / 2.0 - (l.asin() - l * q * (1.0 - 2.0 * l * l))) / 8.0; // S2(1) − S2(L)
    let i_f = a * s0 + s1;
    let i_m = a * s1 + s2;
    let k = 2.0 / PI * c_e * slope;
    ((k * r * i_f).max(0.0), (k * r * r * i_m).max(0.0))
}

/// The environment's state (for the damper's velocity).
#[derive(Debug, Clone)]
pub struct Environment {
    p: EnvironmentParams,
    n: [f64; 3],
    start: [f64; 3],
    prev_x: Option<f64>,
    /// Where the profile's `u`, `w` are measured from (never rebased: the
    /// surface does not move with a new session).
    origin: [f64; 3],
    /// Unit `u` and `w` directions (perpendicular to `n`).
    u: [f64; 3],
    w: [f64; 3],
    prev_xyz: Option<[f64; 3]>,
    friction: [f64; 3],
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let len = dot(v, v).sqrt();
    (len > 1e-9 && len.is_finite()).then(|| v.map(|x| x / len))
}

/// `along` without its part along `n`, unit; another perpendicular if nothing is left.
fn tangent(n: [f64; 3], along: [f64; 3]) -> [f64; 3] {
    let k = dot(along, n);
    let t = [
        along[0] - k * n[0],
        along[1] - k * n[1],
        along[2] - k * n[2],
    ];
    unit(t)
        .or_else(|| unit(cross(n, [0.0, 0.0, 1.0])))
        .or_else(|| unit(cross(n, [1.0, 0.0, 0.0])))
        .unwrap_or([1.0, 0.0, 0.0])
}

impl Environment {
    /// An environment seen from `start` (X Y Z, mm) along unit `n`.
    pub fn new(p: EnvironmentParams, n: [f64; 3], start: [f64; 3]) -> Self {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let n = if len > 0.0 {
            [n[0] / len, n[1] / len, n[2] / len]
        } else {
            [0.0, 0.0, -1.0]
        };
        let u = tangent(n, p.along);
        Self {
            p,
            n,
            start,
            prev_x: None,
            origin: start,
            u,
            w: cross(n, u),
            prev_xyz: None,
            friction: [0.0; 3],
        }
    }

    /// Tangential position `(u, w)` of the tool from the world's first start, mm.
    pub fn tangential(&self, xyz: [f64; 3]) -> (f64, f64) {
        let d = [
            xyz[0] - self.origin[0],
            xyz[1] - self.origin[1],
            xyz[2] - self.origin[2],
        ];
        (dot(d, self.u), dot(d, self.w))
    }

    /// The surface position `X_E` along n under the tool at `xyz`, mm (from the
    /// start pose); `None` where there is no surface.
    pub fn surface_at(&self, xyz: [f64; 3]) -> Option<f64> {
        let (u, w) = self.tangential(xyz);
        self.p.profile.height(u, w).map(|h| self.p.surface - h)
    }

    /// The friction force on the tool at the last [`force`](Self::force), base
    /// frame, N (zero when `μ = 0`, out of contact or at rest).
    pub fn friction(&self) -> [f64; 3] {
        self.friction
    }

    /// Tool position along n from the start pose, mm.
    pub fn position(&self, xyz: [f64; 3]) -> f64 {
        (0..3).map(|i| (xyz[i] - self.start[i]) * self.n[i]).sum()
    }

    /// The contact direction (unit).
    pub fn direction(&self) -> [f64; 3] {
        self.n
    }

    /// Measures from `start` (X Y Z, mm) from now on (a new session's start
    /// pose); the damper forgets the previous position.
    pub fn rebase(&mut self, start: [f64; 3]) {
        self.start = start;
        self.prev_x = None;
    }

    /// The pose positions are measured from (X Y Z, mm).
    pub fn start(&self) -> [f64; 3] {
        self.start
    }

    /// The angle between a flat face perpendicular to the unit `face_normal`
    /// and the local tangent plane of the surface under `xyz`, deg (`None`
    /// where there is no surface).
    pub fn face_misalignment(&self, xyz: [f64; 3], face_normal: [f64; 3]) -> Option<f64> {
        let (u, w) = self.tangential(xyz);
        let (hu, hw) = self.p.profile.gradient(u, w)?;
        let g: [f64; 3] = std::array::from_fn(|i| self.n[i] + hu * self.u[i] + hw * self.w[i]);
        let cos = dot(g, face_normal).abs() / (dot(g, g) * dot(face_normal, face_normal)).sqrt();
        Some(cos.clamp(-1.0, 1.0).acos().to_degrees())
    }

    /// Pressing force F ≥ 0 at the tool position `xyz` after a step of `dt`.
    pub fn force(&mut self, xyz: [f64; 3], dt: f64) -> f64 {
        self.force_face(xyz, dt, None).0
    }

    /// [`force`](Self::force) of a flat tool face: a disc of radius `r` mm
    /// centred on the TCP at `xyz`, perpendicular to the unit `face_normal`
    /// (base frame), on the local tangent plane of the surface under the TCP
    /// ([`face_contact`]). Returns the force along `n` (the spring's, plus the
    /// damper while in contact) and the moment of the contact on the tool about
    /// the TCP, base frame, N·m. `None`: point contact at the TCP, as
    /// [`force`](Self::force), no moment.
    pub fn force_face(
        &mut self,
        xyz: [f64; 3],
        dt: f64,
        face: Option<([f64; 3], f64)>,
    ) -> (f64, [f64; 3]) {
        let x = self.position(xyz);
        let v = match self.prev_x {
            Some(px) if dt > 0.0 => (x - px) / dt,
            _ => 0.0,
        };
        self.prev_x = Some(x);
        let prev_xyz = self.prev_xyz.replace(xyz);
        self.friction = [0.0; 3];
        let Some(surface) = self.surface_at(xyz) else {
            return (0.0, [0.0; 3]);
        };
        let pen = x - surface;
        let mut moment = [0.0; 3];
        let f = match face {
            Some((normal, r)) if r > 0.0 => {
                let (u, w) = self.tangential(xyz);
                let Some((hu, hw)) = self.p.profile.gradient(u, w) else {
                    return (0.0, moment);
                };
                // δ along n of a face point at ρ from the TCP: pen + ρ·G.
                let g_full: [f64; 3] =
                    std::array::from_fn(|i| self.n[i] + hu * self.u[i] + hw * self.w[i]);
                let along = dot(g_full, normal);
                let g: [f64; 3] = std::array::from_fn(|i| g_full[i] - along * normal[i]);
                let slope = dot(g, g).sqrt();
                let (spring, m) = face_contact(self.p.stiffness, pen, slope, r);
                if spring <= 0.0 {
                    return (0.0, moment);
                }
                if m > 0.0 {
                    // On the tool: −M·ĝ × n, N·mm → N·m.
                    let gn = cross(g.map(|c| c / slope), self.n);
                    moment = gn.map(|c| -m * c * 1e-3);
                }
                (spring + self.p.damping * v).max(0.0)
            }
            _ => {
                if pen <= 0.0 {
                    return (0.0, moment);
                }
                (self.p.stiffness * pen + self.p.damping * v).max(0.0)
            }
        };
        if self.p.friction > 0.0
            && let Some(p) = prev_xyz
        {
            let d = [xyz[0] - p[0], xyz[1] - p[1], xyz[2] - p[2]];
            let along_n = dot(d, self.n);
            let t = [
                d[0] - along_n * self.n[0],
                d[1] - along_n * self.n[1],
                d[2] - along_n * self.n[2],
            ];
            if let Some(t) = unit(t) {
                self.friction = t.map(|c| -self.p.friction * f * c);
            }
        }
        (f, moment)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spring_of_eq_10() {
        let p = EnvironmentParams {
            stiffness: 82.0,
            surface: 2.0,
            ..Default::default()
        };
        let mut e = Environment::new(p, [0.0, 0.0, -1.0], [0.0, 0.0, 100.0]);
        // 1 mm down: still 1 mm short of the surface.
        assert_eq!(e.force([0.0, 0.0, 99.0], 0.012), 0.0);
        // 2.5 mm down: 0.5 mm into it.
        assert!((e.force([0.0, 0.0, 97.5], 0.012) - 41.0).abs() < 1e-12);
    }

    #[test]
    fn damper_never_pulls() {
        let p = EnvironmentParams {
            stiffness: 10.0,
            surface: 0.0,
            damping: 100.0,
            ..Default::default()
        };
        let mut e = Environment::new(p, [1.0, 0.0, 0.0], [0.0; 3]);
        e.force([1.0, 0.0, 0.0], 0.01);
        // Withdrawing fast: the damper would pull; contact force stays ≥ 0.
        assert_eq!(e.force([0.5, 0.0, 0.0], 0.01), 0.0);
    }

    #[test]
    fn a_rising_slope_comes_towards_the_tool_and_friction_opposes_motion() {
        let p = EnvironmentParams {
            stiffness: 20.0,
            profile: Profile::Plane {
                slope: 5.0,
                tilt: 0.0,
            },
            friction: 0.5,
            ..Default::default()
        };
        let mut e = Environment::new(p, [0.0, 0.0, -1.0], [0.0, 0.0, 100.0]);
        // 100 mm along X the surface is 100·tan 5° = 8.75 mm higher.
        let rise = 100.0 * 5f64.to_radians().tan();
        assert!((e.surface_at([100.0, 0.0, 0.0]).unwrap() + rise).abs() < 1e-12);
        assert_eq!(e.force([100.0, 0.0, 100.0 + rise], 0.01), 0.0);
        let f = e.force([101.0, 0.0, 100.0 + rise - 1.0], 0.01);
        // 1 mm down and 1 mm further, where the surface is tan 5° higher still.
        let expected = 20.0 * (1.0 + 5f64.to_radians().tan());
        assert!((f - expected).abs() < 1e-9, "{f}");
        let fr = e.friction();
        assert!(
            (fr[0] + 0.5 * f).abs() < 1e-9 && fr[1].abs() < 1e-12,
            "{fr:?}"
        );
    }

    /// The closed forms of [`face_contact`] against a direct sum over the disc
    /// (a 2000 × 2000 grid of springs), fully in contact, with one edge lifted
    /// and on the edge alone.
    #[test]
    fn a_flat_face_s_force_and_moment_are_the_winkler_integrals() {
        let (c_e, r) = (82.0, 20.0);
        let k = c_e / (std::f64::consts::PI * r * r);
        let n = 2000;
        let h = 2.0 * r / n as f64;
        for (pen, slope) in [
            (1.0, 0.01),
            (0.61, 10f64.to_radians().tan()),
            (0.5, 0.05),
            (-0.5, 0.05),
            (0.0, 0.1),
        ] {
            let (mut f, mut m) = (0.0, 0.0);
            for i in 0..n {
                let y = -r + (i as f64 + 0.5) * h;
                for j in 0..n {
                    let x = -r + (j as f64 + 0.5) * h;
                    if x * x + y * y <= r * r {
                        let d = pen + slope * y;
                        if d > 0.0 {
                            f += k * d * h * h;
                            m += k * d * y * h * h;
                        }
                    }
                }
            }
            let (fc, mc) = face_contact(c_e, pen, slope, r);
            assert!(
                (fc - f).abs() <= 2e-3 * f.max(1.0),
                "{pen} {slope}: {fc} vs {f}"
            );
            assert!(
                (mc - m).abs() <= 2e-3 * m.max(1.0),
                "{pen} {slope}: {mc} vs {m}"
            );
        }
        // Fully in contact: F = c_E·pen, M = c_E·r²/4·slope exactly.
        let (f, m) = face_contact(82.0, 1.0, 0.01, 20.0);
        assert_eq!(f, 82.0);
        assert!((m - 82.0 * 400.0 / 4.0 * 0.01).abs() < 1e-9);
        // Aligned (slope 0): point contact; off the surface: nothing.
        assert_eq!(face_contact(82.0, 0.5, 0.0, 20.0), (41.0, 0.0));
        assert_eq!(face_contact(82.0, -2.0, 0.05, 20.0), (0.0, 0.0));
    }

    #[test]
    fn a_tilted_face_on_a_tilted_plate_is_turned_towards_it() {
        // Plate rising 10° along X (n = −Z), tool pointing straight down.
        let p = EnvironmentParams {
            stiffness: 82.0,
            profile: Profile::Plane {
                slope: 10.0,
                tilt: 0.0,
            },
            ..Default::default()
        };
        let mut e = Environment::new(p, [0.0, 0.0, -1.0], [0.0; 3]);
        let down = [0.0, 0.0, -1.0];
        assert!((e.face_misalignment([0.0; 3], down).unwrap() - 10.0).abs() < 1e-9);
        // 1 mm into the plate at the TCP.
        let (f, tau) = e.force_face([0.0, 0.0, -1.0], 0.012, Some((down, 20.0)));
        let (fc, m) = face_contact(82.0, 1.0, 10f64.to_radians().tan(), 20.0);
        assert!((f - fc).abs() < 1e-9 && f > 0.0);
        // The +X side is pressed deeper (the plate rises towards the tool
        // there), so the moment on the tool turns it about −Y... i.e. lifts
        // its +X edge: τ = −M·x̂ × (−ẑ) = −M·ŷ.
        assert!((tau[1] + m * 1e-3).abs() < 1e-12, "{tau:?}");
        assert!(tau[0].abs() < 1e-12 && tau[2].abs() < 1e-12, "{tau:?}");
        // The point contact at the same place is unchanged by any of this.
        let mut point = Environment::new(p, [0.0, 0.0, -1.0], [0.0; 3]);
        assert_eq!(point.force([0.0, 0.0, -1.0], 0.012), 82.0);
    }

    #[test]
    fn the_cylinder_ends_and_the_flat_default_is_the_paper_spring() {
        let c = Profile::Cylinder {
            crest: 50.0,
            radius: 400.0,
        };
        assert_eq!(c.height(50.0, 0.0), Some(0.0));
        assert!((c.height(450.0, 3.0).is_none()));
        let h = c.height(0.0, 0.0).unwrap();
        assert!((h - ((400f64 * 400.0 - 2500.0).sqrt() - 400.0)).abs() < 1e-12);
        let mut f = crate::config::Findings::default();
        Profile::Sinusoid {
            amplitude: 1.0,
            wavelength: 0.0,
            phase: 0.0,
        }
        .check(&mut f);
        assert!(f.refuses());
        let e = Environment::new(EnvironmentParams::default(), [0.0, 0.0, -1.0], [0.0; 3]);
        assert_eq!(e.surface_at([123.0, -45.0, 7.0]), Some(0.0));
    }
}
