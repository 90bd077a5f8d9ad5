//! The truth CSV's inertial position and velocity columns, checked against
//! the Kepler orbit an independent propagator would fly: with the harmonics
//! and SRP off and no thrust, each spacecraft stays on its circular orbit
//! (radius, speed and energy conserved) at the analytic argument of
//! latitude.

#![allow(clippy::panic)] // test failures report through panic

use sim_host::truth::gravity::EGM96_GM_M3_S2;
use sim_host::truth::orbit::circular_state;
use sim_host::truth::{write_truth_csv_header, TruthConfig, World};

/// The truth CSV of `steps` thrust-free steps on a point-mass orbit: its
/// header's columns and its rows.
fn point_mass_csv(steps: usize) -> (TruthConfig, Vec<String>, Vec<Vec<f64>>) {
    let mut cfg = TruthConfig::default();
    cfg.orbit.sh_degree = 0;
    cfg.srp.enabled = false;
    let mut w = World::new(&cfg, 7).unwrap_or_else(|e| panic!("world: {e}"));
    let mut text = Vec::new();
    write_truth_csv_header(&mut text).unwrap_or_else(|e| panic!("header: {e}"));
    for _ in 0..steps {
        w.step(&[0.0; 12], &[0.0; 12])
            .unwrap_or_else(|e| panic!("step: {e}"));
        w.truth_row()
            .write_csv(&mut text)
            .unwrap_or_else(|e| panic!("row: {e}"));
    }
    let text = String::from_utf8(text).unwrap_or_default();
    let mut lines = text.lines();
    let cols = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    (cfg, cols, rows)
}

fn column(cols: &[String], name: &str) -> usize {
    cols.iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name} in {cols:?}"))
}

#[test]
fn position_and_velocity_follow_the_kepler_orbit() {
    let (cfg, cols, rows) = point_mass_csv(2000);
    let o = cfg.orbit;
    let n_rad_s = (EGM96_GM_M3_S2 / o.radius_m.powi(3)).sqrt();
    let energy0 = -EGM96_GM_M3_S2 / (2.0 * o.radius_m);
    for (craft, prefix) in [(0.0, ""), (1.0, "s_")] {
        let at = |name: &str| column(&cols, &format!("{prefix}{name}"));
        let (ix, iv) = (at("x_m"), at("vx_m_s"));
        for row in &rows {
            let t_s = row[column(&cols, "t_s")];
            let r = [row[ix], row[ix + 1], row[ix + 2]];
            let v = [row[iv], row[iv + 1], row[iv + 2]];
            let r_m = r.iter().map(|x| x * x).sum::<f64>().sqrt();
            let v2 = v.iter().map(|x| x * x).sum::<f64>();
            // Radius and energy of the circular orbit, to 1e-12 relative
            // (RK4 at n dt = 2e-6 is far below that over 200 s).
            assert!(
                (r_m / o.radius_m - 1.0).abs() < 1e-12,
                "{prefix}|r| {r_m} m at {t_s} s"
            );
            let energy = v2 / 2.0 - EGM96_GM_M3_S2 / r_m;
            assert!(
                (energy / energy0 - 1.0).abs() < 1e-12,
                "{prefix}energy at {t_s} s"
            );
            let u = o.arg_lat_primary_rad + craft * o.separation_rad + n_rad_s * t_s;
            let want = circular_state(EGM96_GM_M3_S2, o.radius_m, o.inclination_rad, o.raan_rad, u);
            for k in 0..3 {
                // 1 mm of 1e8 m and 1 um/s of 2 km/s: the columns are the
                // state itself, not a rounded or delayed copy of it.
                assert!(
                    (r[k] - want.r_m[k]).abs() < 1e-3,
                    "{prefix}r[{k}] at {t_s} s"
                );
                assert!(
                    (v[k] - want.v_m_s[k]).abs() < 1e-6,
                    "{prefix}v[{k}] at {t_s} s"
                );
            }
        }
    }
}
