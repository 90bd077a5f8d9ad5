//! Earth gravity: point mass plus spherical harmonics (eq. 41), the
//! gravity-gradient torque and the gravity-gradient tensor.
//!
//! Coefficients: EGM96 (Lemoine et al. 1998, NASA/TP-1998-206861), tide-free,
//! fully normalised in the geodetic (4 pi) sense,
//! `N_nm = sqrt((2 - delta_m0) (2n + 1) (n - m)! / (n + m)!)`, degrees 2-8,
//! with GM = 3.986004415e14 m^3/s^2 and reference radius 6378136.3 m. The
//! values were taken from two independent public transcriptions that agree
//! digit for digit (GPSTk `EGM96GravityModel.cpp` and an ICGEM `EGM96.gfc`
//! subset).
//!
//! Evaluation: the Cunningham V/W recursion (Montenbruck and Gill,
//! "Satellite Orbits", sec. 3.2.4, eqs. 3.29-3.33) in Earth-fixed Cartesian
//! coordinates, which has no pole singularity and is stable at these
//! degrees. The coefficients are de-normalised once at construction (at
//! degree <= 8 the factors stay within 1e-6..1e2, so nothing is lost), and
//! the recursion coefficients are tabulated once, so one evaluation costs
//! only the multiply-adds.
//!
//! Earth rotation: GMST = omega_E t (omega_E = 7.292115e-5 rad/s, GMST = 0 at
//! t = 0), about the inertial Z axis; no precession, nutation or polar motion.

use nalgebra::{Matrix3, Vector3};

/// EGM96 GM, m^3/s^2.
pub const EGM96_GM_M3_S2: f64 = 3.986004415e14;
/// EGM96 reference radius, m.
pub const EGM96_RADIUS_M: f64 = 6378136.3;
/// Earth rotation rate for the GMST model, rad/s.
pub const EARTH_ROTATION_RAD_S: f64 = 7.292115e-5;
/// Highest degree embedded.
pub const MAX_DEGREE: usize = 8;

/// EGM96 fully normalised (n, m, C, S), degrees 2-8.
pub const EGM96_NORMALIZED: [(usize, usize, f64, f64); 42] = [
    (2, 0, -0.484165371736e-03, 0.0),
    (2, 1, -0.186987635955e-09, 0.119528012031e-08),
    (2, 2, 0.243914352398e-05, -0.140016683654e-05),
    (3, 0, 0.957254173792e-06, 0.0),
    (3, 1, 0.202998882184e-05, 0.248513158716e-06),
    (3, 2, 0.904627768605e-06, -0.619025944205e-06),
    (3, 3, 0.721072657057e-06, 0.141435626958e-05),
    (4, 0, 0.539873863789e-06, 0.0),
    (4, 1, -0.536321616971e-06, -0.473440265853e-06),
    (4, 2, 0.350694105785e-06, 0.662671572540e-06),
    (4, 3, 0.990771803829e-06, -0.200928369177e-06),
    (4, 4, -0.188560802735e-06, 0.308853169333e-06),
    (5, 0, 0.685323475630e-07, 0.0),
    (5, 1, -0.621012128528e-07, -0.944226127525e-07),
    (5, 2, 0.652438297612e-06, -0.323349612668e-06),
    (5, 3, -0.451955406071e-06, -0.214847190624e-06),
    (5, 4, -0.295301647654e-06, 0.496658876769e-07),
    (5, 5, 0.174971983203e-06, -0.669384278219e-06),
    (6, 0, -0.149957994714e-06, 0.0),
    (6, 1, -0.760879384947e-07, 0.262890545501e-07),
    (6, 2, 0.481732442832e-07, -0.373728201347e-06),
    (6, 3, 0.571730990516e-07, 0.902694517163e-08),
    (6, 4, -0.862142660109e-07, -0.471408154267e-06),
    (6, 5, -0.267133325490e-06, -0.536488432483e-06),
    (6, 6, 0.967616121092e-08, -0.237192006935e-06),
    (7, 0, 0.909789371450e-07, 0.0),
    (7, 1, 0.279872910488e-06, 0.954336911867e-07),
    (7, 2, 0.329743816488e-06, 0.930667596042e-07),
    (7, 3, 0.250398657706e-06, -0.217198608738e-06),
    (7, 4, -0.275114355257e-06, -0.123800392323e-06),
    (7, 5, 0.193765507243e-08, 0.177377719872e-07),
    (7, 6, -0.358856860645e-06, 0.151789817739e-06),
    (7, 7, 0.109185148045e-08, 0.244415707993e-07),
    (8, 0, 0.496711667324e-07, 0.0),
    (8, 1, 0.233422047893e-07, 0.590060493411e-07),
    (8, 2, 0.802978722615e-07, 0.654175425859e-07),
    (8, 3, -0.191877757009e-07, -0.863454445021e-07),
    (8, 4, -0.244600105471e-06, 0.700233016934e-07),
    (8, 5, -0.255352403037e-07, 0.891462164788e-07),
    (8, 6, -0.657361610961e-07, 0.309238461807e-06),
    (8, 7, 0.672811580072e-07, 0.747440473633e-07),
    (8, 8, -0.124092493016e-06, 0.120533165603e-06),
];

/// Triangular index of (n, m).
#[inline]
const fn idx(n: usize, m: usize) -> usize {
    n * (n + 1) / 2 + m
}

/// Size of the V/W tables: degrees 0..=MAX_DEGREE+1.
const VW_LEN: usize = idx(MAX_DEGREE + 2, 0);

/// Error building a gravity model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GravityError {
    /// Degree above [`MAX_DEGREE`].
    DegreeTooHigh,
    /// A coefficient row with m > n or n above the model degree.
    BadCoefficient,
    /// GM or radius not finite and positive.
    BadConstant,
}

/// A spherical-harmonic gravity field (eq. 41), Earth-fixed evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct GravityModel {
    gm_m3_s2: f64,
    radius_m: f64,
    n_max: usize,
    /// Un-normalised C_nm, S_nm (C_00 = 1 is the point mass).
    c: [f64; VW_LEN],
    s: [f64; VW_LEN],
    /// Recursion coefficients: (2n-1)/(n-m) and (n+m-1)/(n-m).
    rec_a: [f64; VW_LEN],
    rec_b: [f64; VW_LEN],
    /// The acceleration's integer factors as floats, at (n, m):
    /// (n-m+1)(n-m+2) and n-m+1 (tabulated: converting them took more
    /// instructions than the multiply-adds they scale).
    fac_xy: [f64; VW_LEN],
    fac_z: [f64; VW_LEN],
}

/// `N_nm` of the geodetic full normalisation.
fn normalisation(n: usize, m: usize) -> f64 {
    // (n-m)!/(n+m)! as a product, exact enough at these degrees.
    let mut ratio = 1.0;
    for k in (n - m + 1)..=(n + m) {
        ratio /= k as f64;
    }
    let k = if m == 0 { 1.0 } else { 2.0 };
    (k * (2 * n + 1) as f64 * ratio).sqrt()
}

impl GravityModel {
    /// EGM96 truncated at degree and order `n_max` (0 gives the point mass).
    pub fn egm96(n_max: usize) -> Result<Self, GravityError> {
        let rows: Vec<_> = EGM96_NORMALIZED
            .iter()
            .copied()
            .filter(|r| r.0 <= n_max)
            .collect();
        Self::from_normalized(EGM96_GM_M3_S2, EGM96_RADIUS_M, n_max, &rows)
    }

    /// A field from fully normalised rows `(n, m, C, S)` (degree >= 1; the
    /// point-mass C_00 = 1 is implied).
    pub fn from_normalized(
        gm_m3_s2: f64,
        radius_m: f64,
        n_max: usize,
        rows: &[(usize, usize, f64, f64)],
    ) -> Result<Self, GravityError> {
        if n_max > MAX_DEGREE {
            return Err(GravityError::DegreeTooHigh);
        }
        if !(gm_m3_s2.is_finite() && gm_m3_s2 > 0.0 && radius_m.is_finite() && radius_m > 0.0) {
            return Err(GravityError::BadConstant);
        }
        let mut c = [0.0; VW_LEN];
        let mut s = [0.0; VW_LEN];
        c[0] = 1.0;
        for &(n, m, cn, sn) in rows {
            if m > n || n > n_max || n == 0 || !cn.is_finite() || !sn.is_finite() {
                return Err(GravityError::BadCoefficient);
            }
            let f = normalisation(n, m);
            c[idx(n, m)] = cn * f;
            s[idx(n, m)] = sn * f;
        }
        let mut rec_a = [0.0; VW_LEN];
        let mut rec_b = [0.0; VW_LEN];
        for n in 1..=MAX_DEGREE + 1 {
            for m in 0..n {
                let nm = (n - m) as f64;
                rec_a[idx(n, m)] = (2 * n - 1) as f64 / nm;
                rec_b[idx(n, m)] = (n + m - 1) as f64 / nm;
            }
        }
        let mut fac_xy = [0.0; VW_LEN];
        let mut fac_z = [0.0; VW_LEN];
        for n in 0..=MAX_DEGREE {
            for m in 0..=n {
                fac_xy[idx(n, m)] = ((n - m + 1) * (n - m + 2)) as f64;
                fac_z[idx(n, m)] = (n - m + 1) as f64;
            }
        }
        Ok(Self {
            gm_m3_s2,
            radius_m,
            n_max,
            c,
            s,
            rec_a,
            rec_b,
            fac_xy,
            fac_z,
        })
    }

    /// GM, m^3/s^2.
    pub fn gm_m3_s2(&self) -> f64 {
        self.gm_m3_s2
    }

    /// The V_nm, W_nm tables up to degree `top` (Montenbruck-Gill eq. 3.31),
    /// written into the caller's: returned by value, both were copied at
    /// each of the four evaluations a control step.
    #[inline]
    fn vw(&self, r: &Vector3<f64>, top: usize, v: &mut [f64; VW_LEN], w: &mut [f64; VW_LEN]) {
        let r2 = r.norm_squared();
        let re = self.radius_m;
        let rho = re * re / r2;
        let (x0, y0, z0) = (re * r.x / r2, re * r.y / r2, re * r.z / r2);
        v[0] = re / r2.sqrt();
        for m in 0..=top {
            if m > 0 {
                let p = idx(m - 1, m - 1);
                let k = (2 * m - 1) as f64;
                v[idx(m, m)] = k * (x0 * v[p] - y0 * w[p]);
                w[idx(m, m)] = k * (x0 * w[p] + y0 * v[p]);
            }
            if m < top {
                let i = idx(m + 1, m);
                let p = idx(m, m);
                v[i] = self.rec_a[i] * z0 * v[p];
                w[i] = self.rec_a[i] * z0 * w[p];
            }
            for n in (m + 2)..=top {
                let i = idx(n, m);
                let (p1, p2) = (idx(n - 1, m), idx(n - 2, m));
                let (a, b) = (self.rec_a[i] * z0, self.rec_b[i] * rho);
                v[i] = a * v[p1] - b * v[p2];
                w[i] = a * w[p1] - b * w[p2];
            }
        }
    }

    fn accel_from(&self, r_m: &Vector3<f64>, n_min: usize) -> Vector3<f64> {
        let (mut v, mut w) = ([0.0; VW_LEN], [0.0; VW_LEN]);
        self.vw(r_m, self.n_max + 1, &mut v, &mut w);
        let (mut ax, mut ay, mut az) = (0.0, 0.0, 0.0);
        for n in (n_min..=self.n_max).rev() {
            // m = 0 first, then m = 1..=n: the order of the sums as one loop.
            let (c, s) = (self.c[idx(n, 0)], self.s[idx(n, 0)]);
            let (i1, i0) = (idx(n + 1, 1), idx(n + 1, 0));
            ax -= c * v[i1];
            ay -= c * w[i1];
            az += self.fac_z[idx(n, 0)] * (-c * v[i0] - s * w[i0]);
            for m in 1..=n {
                let (c, s) = (self.c[idx(n, m)], self.s[idx(n, m)]);
                let (ip, im) = (idx(n + 1, m + 1), idx(n + 1, m - 1));
                let fac = self.fac_xy[idx(n, m)];
                ax += 0.5 * (-c * v[ip] - s * w[ip] + fac * (c * v[im] + s * w[im]));
                ay += 0.5 * (-c * w[ip] + s * v[ip] + fac * (-c * w[im] + s * v[im]));
                let i0 = idx(n + 1, m);
                az += self.fac_z[idx(n, m)] * (-c * v[i0] - s * w[i0]);
            }
        }
        Vector3::new(ax, ay, az) * (self.gm_m3_s2 / (self.radius_m * self.radius_m))
    }

    fn potential_from(&self, r_m: &Vector3<f64>, n_min: usize) -> f64 {
        let (mut v, mut w) = ([0.0; VW_LEN], [0.0; VW_LEN]);
        self.vw(r_m, self.n_max, &mut v, &mut w);
        let mut u = 0.0;
        for n in (n_min..=self.n_max).rev() {
            for m in 0..=n {
                let i = idx(n, m);
                u += self.c[i] * v[i] + self.s[i] * w[i];
            }
        }
        u * self.gm_m3_s2 / self.radius_m
    }

    /// Gravitational acceleration (gradient of eq. 41), Earth-fixed, m/s^2.
    pub fn acceleration_ecef(&self, r_ecef_m: &Vector3<f64>) -> Vector3<f64> {
        self.accel_from(r_ecef_m, 0)
    }

    /// Acceleration of the non-spherical part only (degrees >= 2), m/s^2.
    pub fn acceleration_nonspherical_ecef(&self, r_ecef_m: &Vector3<f64>) -> Vector3<f64> {
        self.accel_from(r_ecef_m, 2)
    }

    /// Potential U of eq. 41 (positive, U = GM/r for the point mass), m^2/s^2.
    pub fn potential_ecef(&self, r_ecef_m: &Vector3<f64>) -> f64 {
        self.potential_from(r_ecef_m, 0)
    }

    /// Potential of the non-spherical part only (degrees >= 2), m^2/s^2.
    pub fn potential_nonspherical_ecef(&self, r_ecef_m: &Vector3<f64>) -> f64 {
        self.potential_from(r_ecef_m, 2)
    }

    fn eci(&self, r_eci_m: &Vector3<f64>, t_s: f64, n_min: usize) -> Vector3<f64> {
        let (s, c) = (EARTH_ROTATION_RAD_S * t_s).sin_cos();
        // Earth-fixed = Rz(-gmst) inertial.
        let r_ecef = Vector3::new(
            c * r_eci_m.x + s * r_eci_m.y,
            -s * r_eci_m.x + c * r_eci_m.y,
            r_eci_m.z,
        );
        let a = self.accel_from(&r_ecef, n_min);
        Vector3::new(c * a.x - s * a.y, s * a.x + c * a.y, a.z)
    }

    /// Acceleration in inertial axes at time `t_s` (GMST = omega_E t), m/s^2.
    pub fn acceleration_eci(&self, r_eci_m: &Vector3<f64>, t_s: f64) -> Vector3<f64> {
        self.eci(r_eci_m, t_s, 0)
    }

    /// Non-spherical part (degrees >= 2) in inertial axes at `t_s`, m/s^2.
    pub fn acceleration_nonspherical_eci(&self, r_eci_m: &Vector3<f64>, t_s: f64) -> Vector3<f64> {
        self.eci(r_eci_m, t_s, 2)
    }
}

/// Gravity-gradient torque `3 mu / r^3  r_hat x (J r_hat)` with `r_hat` the
/// unit geocentric position in body axes, N m.
#[inline]
pub fn gravity_gradient_torque_nm(
    gm_m3_s2: f64,
    r_body_m: &Vector3<f64>,
    inertia_kg_m2: &Matrix3<f64>,
) -> Vector3<f64> {
    let r = r_body_m.norm();
    let u = r_body_m / r;
    u.cross(&(inertia_kg_m2 * u)) * (3.0 * gm_m3_s2 / (r * r * r))
}

/// Point-mass gravity-gradient tensor `mu / r^3 (3 r_hat r_hat^T - I)` in the
/// axes of `r_m`, 1/s^2 (the harmonics change it by under 1e-5 relative at
/// 1e8 m, so they are left out here).
#[inline]
pub fn gravity_gradient_tensor(gm_m3_s2: f64, r_m: &Vector3<f64>) -> Matrix3<f64> {
    let r = r_m.norm();
    let u = r_m / r;
    (u * u.transpose() * 3.0 - Matrix3::identity()) * (gm_m3_s2 / (r * r * r))
}

impl core::fmt::Display for GravityError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::DegreeTooHigh => f.write_str("gravity: degree above the model's"),
            Self::BadCoefficient => {
                f.write_str("gravity: coefficient row with m > n or n above the model degree")
            }
            Self::BadConstant => f.write_str("gravity: GM or radius not finite and positive"),
        }
    }
}

impl std::error::Error for GravityError {}
