//! Solar radiation pressure on a polyhedral body, eqs. 36-40.
//!
//! Sun direction fixed in inertial space (a configuration value); shadowing
//! (Earth and self-shadowing) ignored; a facet with cos(alpha) <= 0 is unlit.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Speed of light, m/s.
pub const SPEED_OF_LIGHT_M_S: f64 = 299_792_458.0;

/// Optical coefficients of a surface (absorbed, specular, diffuse,
/// transmitted fractions; eq. 37 requires them to sum to 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Optics {
    /// Absorbed fraction.
    pub ca: f64,
    /// Specularly reflected fraction.
    pub cs: f64,
    /// Diffusely reflected fraction.
    pub cd: f64,
    /// Transmitted fraction.
    pub ct: f64,
}

impl Default for Optics {
    /// Typical of multi-layer insulation and solar cells (chosen, not from
    /// the paper): Ca 0.6, Cs 0.2, Cd 0.2, Ct 0.
    fn default() -> Self {
        Self {
            ca: 0.6,
            cs: 0.2,
            cd: 0.2,
            ct: 0.0,
        }
    }
}

/// One flat facet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facet {
    /// Area, m^2.
    pub area_m2: f64,
    /// Outward unit normal, body axes.
    pub normal: Vector3<f64>,
    /// Centroid from the nominal COM, body axes, m.
    pub centroid_m: Vector3<f64>,
}

/// Radiation pressure `P = Phi / c`, eq. 36, N/m^2.
#[inline]
pub fn solar_pressure_n_m2(irradiance_w_m2: f64) -> f64 {
    irradiance_w_m2 / SPEED_OF_LIGHT_M_S
}

/// Force on one facet, eq. 38; `s` is the unit vector towards the Sun (body).
#[inline]
pub fn facet_force_n(
    p_n_m2: f64,
    facet: &Facet,
    optics: &Optics,
    s: &Vector3<f64>,
) -> Vector3<f64> {
    let cos_a = facet.normal.dot(s);
    if cos_a <= 0.0 {
        return Vector3::zeros();
    }
    let k = p_n_m2 * cos_a * facet.area_m2;
    -s * (k * (1.0 - optics.cs)) - facet.normal * (2.0 * k * (optics.cs * cos_a + optics.cd / 3.0))
}

/// The six faces of a box of edges `lx, ly, lz` (m) centred on the nominal COM.
pub fn box_facets(lx: f64, ly: f64, lz: f64) -> [Facet; 6] {
    let f = |n: Vector3<f64>, area: f64, half: f64| Facet {
        area_m2: area,
        normal: n,
        centroid_m: n * half,
    };
    [
        f(Vector3::x(), ly * lz, lx / 2.0),
        f(-Vector3::x(), ly * lz, lx / 2.0),
        f(Vector3::y(), lx * lz, ly / 2.0),
        f(-Vector3::y(), lx * lz, ly / 2.0),
        f(Vector3::z(), lx * ly, lz / 2.0),
        f(-Vector3::z(), lx * ly, lz / 2.0),
    ]
}

/// Total force (eq. 39) and torque about the true COM (eq. 40 with the facet
/// centroid taken from the true COM, `r_k - d`), body axes, N and N m.
#[inline]
pub fn srp_force_torque(
    p_n_m2: f64,
    facets: &[Facet],
    optics: &Optics,
    sun_body: &Vector3<f64>,
    com_offset_m: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let mut f = Vector3::zeros();
    let mut tau = Vector3::zeros();
    for facet in facets {
        let fk = facet_force_n(p_n_m2, facet, optics, sun_body);
        f += fk;
        tau += (facet.centroid_m - com_offset_m).cross(&fk);
    }
    (f, tau)
}
