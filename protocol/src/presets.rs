//! The paper's spacecraft, written once: its inertia and the benchmark
//! thruster layout, used by the truth's defaults, the flight software's
//! presets and the tests alike.

use crate::frames::{ThrusterSpec, MAX_THRUSTERS};
use heapless::Vec;

/// Inertia of the paper's spacecraft about its nominal COM, body axes,
/// kg m^2.
pub const PAPER_INERTIA_KG_M2: [[f64; 3]; 3] =
    [[1020.0, 0.0, 0.0], [0.0, 1823.0, 0.0], [0.0, 0.0, 1018.0]];

/// Mass of the paper's spacecraft, kg.
pub const PAPER_MASS_KG: f64 = 600.0;

/// Maximum thrust of each thruster of the benchmark layout, N (100 uN).
pub const PAPER_MAX_THRUST_N: f64 = 100e-6;

/// The benchmark layout (docs/design.md, "Thrusters"): four clusters at
/// `c = (sx, sy, sx*sy/2)` m for `(sx, sy)` in `(+,+), (+,-), (-,+), (-,-)`,
/// each with three thrusters pushing inward along `(-sx,0,0)`, `(0,-sy,0)`,
/// `(0,0,-sx*sy)`; index `k = 3*cluster + axis`.
pub fn paper_thruster_layout() -> Vec<ThrusterSpec, MAX_THRUSTERS> {
    let mut v = Vec::new();
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let r_m = [sx, sy, sx * sy * 0.5];
        for dir in [[-sx, 0.0, 0.0], [0.0, -sy, 0.0], [0.0, 0.0, -sx * sy]] {
            // 12 thrusters fit in 16: the push cannot fail.
            let _ = v.push(ThrusterSpec {
                r_m,
                dir,
                max_n: PAPER_MAX_THRUST_N,
            });
        }
    }
    v
}
