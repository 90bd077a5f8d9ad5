//! The triangle's truth: three spacecraft, two body-fixed telescopes each,
//! every beam and link (docs/design.md, "Pointing truth").

#![allow(clippy::panic)] // test failures report through panic

use nalgebra::{UnitQuaternion, Vector3};
use sim_host::truth::pointing::{beam_tilt, Telescope};
use sim_host::truth::{Constellation, SecondTelescope, TruthConfig, World};

fn triangle() -> TruthConfig {
    TruthConfig {
        constellation: Constellation::Triangle,
        ..TruthConfig::default()
    }
}

fn world(cfg: &TruthConfig) -> World {
    match World::new(cfg, 7) {
        Ok(w) => w,
        Err(e) => panic!("world: {e:?}"),
    }
}

/// Angle at spacecraft `at` between the lines of sight to `p` and `q`, rad.
fn corner_angle_rad(w: &World, at: usize, p: usize, q: usize) -> f64 {
    let r = |i: usize| w.plant(i).map(|s| s.orbit.r_m).unwrap_or_default();
    let (a, b) = (r(p) - r(at), r(q) - r(at));
    a.cross(&b).norm().atan2(a.dot(&b))
}

#[test]
fn a_triangle_starts_with_every_beam_on_its_line_of_sight() {
    let w = world(&triangle());
    assert_eq!(w.craft_count(), 3);
    assert_eq!(
        w.beam_names(),
        ["A->B", "B->A", "A->C", "B->C", "C->A", "C->B"]
    );
    let p = w.pointing();
    assert_eq!(p.beams().len(), 6);
    for (b, name) in p.beams().iter().zip(w.beam_names()) {
        assert!(b.total_rad < 1e-12, "{name}: {:e}", b.total_rad);
    }
    for r in p.links_relative_rad() {
        assert!(*r < 1e-12, "{r:e}");
    }
    // 120 degrees apart on the orbit: equilateral, so each second telescope
    // is 60 degrees from the first, on the side the third spacecraft is.
    let sixty = 60f64.to_radians();
    for (which, want) in [(0, sixty), (1, -sixty), (2, sixty)] {
        let Some(a) = w.beam2_azimuth_rad(which) else {
            panic!("spacecraft {which} has no second telescope")
        };
        assert!((a - want).abs() < 1e-9, "{which}: {a}");
    }
    // A pair keeps its one telescope each.
    let pair = world(&TruthConfig::default());
    assert_eq!(pair.beam_names(), ["A->B", "B->A"]);
    assert_eq!(pair.beam2_azimuth_rad(0), None);
    assert_eq!(pair.pointing().beams().len(), 2);
}

#[test]
fn the_second_telescope_sees_a_rotation_through_its_own_axes() {
    // A second telescope at 60 degrees: a body rotation theta tilts its beam
    // by theta . y2 about y2 = (-sin a, cos a, 0) and theta . z about z.
    let a = 60f64.to_radians();
    let los_b = Vector3::new(a.cos(), a.sin(), 0.0);
    let Some(t) = Telescope::in_plane(&(3.0 * los_b)) else {
        panic!("telescope")
    };
    assert!((t.azimuth_rad() - a).abs() < 1e-15);
    let q0 = UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0);
    let los_i = q0 * los_b;
    assert!(t.tilt(&q0, &los_i).total_rad < 1e-15);
    let theta = 10e-9;
    for (axis, want_y, want_z) in [
        (Vector3::x(), -a.sin() * theta, 0.0),
        (Vector3::y(), a.cos() * theta, 0.0),
        (Vector3::z(), 0.0, theta),
    ] {
        let q = q0 * UnitQuaternion::from_scaled_axis(axis * theta);
        let tilt = t.tilt(&q, &los_i);
        assert!(
            (tilt.about_y_rad - want_y).abs() < 1e-15,
            "{axis:?}: {tilt:?}"
        );
        assert!(
            (tilt.about_z_rad - want_z).abs() < 1e-15,
            "{axis:?}: {tilt:?}"
        );
        // The first telescope (+X) is blind to the roll.
        let first = beam_tilt(&q, &(q0 * Vector3::x()));
        let roll_only = axis == Vector3::x();
        assert!(!roll_only || first.total_rad < 1e-15);
    }
}

#[test]
fn a_kepler_triangle_stays_equilateral_and_a_perturbed_one_is_followed_by_the_tracking_telescopes()
{
    // No harmonics, no SRP: three equal circular orbits, a rigid triangle.
    let mut kepler = triangle();
    kepler.orbit.sh_degree = 0;
    kepler.srp.enabled = false;
    let perturbed = triangle();
    let body_fixed = TruthConfig {
        second_telescope: SecondTelescope::BodyFixed,
        ..triangle()
    };
    let steps: usize = std::env::var("TRIANGLE_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    let sixty = 60f64.to_radians();
    let mut worlds = [kepler, perturbed, body_fixed].map(|c| world(&c));
    let idle = vec![0.0; 12];
    for w in &mut worlds {
        for _ in 0..steps {
            if w.step_all(&[&idle, &idle, &idle]).is_err() {
                panic!("step");
            }
        }
    }
    let corner = |w: &World, (a, p, q): (usize, usize, usize)| corner_angle_rad(w, a, p, q) - sixty;
    let corners = [(0, 1, 2), (1, 0, 2), (2, 0, 1)];
    let drift = |w: &World| {
        corners
            .iter()
            .map(|c| corner(w, *c).abs())
            .fold(0.0, f64::max)
    };
    let [kepler, perturbed, body_fixed] = &worlds;
    assert!(drift(kepler) < 1e-12, "Kepler: {:e} rad", drift(kepler));
    // The harmonics and SRP bend the triangle, slowly.
    assert!(drift(perturbed) > 1e3 * drift(kepler).max(1e-15));
    eprintln!(
        "corner angle off 60 deg after {:.0} s: Kepler {:.3e} rad, perturbed {:.3e} rad",
        steps as f64 * 0.1,
        drift(kepler),
        drift(perturbed)
    );
    // The same spacecraft (zero thrust, same seed) seen by both kinds of
    // second telescope: a body-fixed one is off in the plane from the first
    // by the corner's change, a tracking one by nothing. Beams in the order
    // of `beam_names`: the second telescopes are 2 (A), 3 (B), 5 (C), the
    // first ones 0, 1, 4.
    // The attitude flies free here (no thrust), so over much more than the
    // default 300 s its own drift makes the first-order comparison
    // meaningless; `TRIANGLE_STEPS=36000` then only measures the corner
    // (6.9e-9 rad in 3600 s).
    if steps > 3000 {
        return;
    }
    let (pt, pf) = (perturbed.pointing(), body_fixed.pointing());
    for ((second, first), c) in [(2, 0), (3, 1), (5, 4)].into_iter().zip(corners) {
        let in_plane = |p: &sim_host::truth::PointingTruth| {
            p.beam[second].about_z_rad - p.beam[first].about_z_rad
        };
        // To first order in the attitude's own drift (free over the run,
        // so it reaches microradians): 1% of the change.
        let change = corner(perturbed, c).abs();
        assert!(
            in_plane(&pt).abs() < 1e-2 * change,
            "tracking {second}: {:e} against {change:e}",
            in_plane(&pt)
        );
        assert!(
            (in_plane(&pf).abs() - change).abs() < 1e-2 * change,
            "body-fixed {second}: {:e} against {change:e}",
            in_plane(&pf)
        );
    }
}

#[test]
fn a_triangle_run_reports_every_beam_and_link_and_a_pair_refuses_a_tertiary() {
    let Some(mut s) = sim_host::scenario::builtins()
        .into_iter()
        .find(|s| s.name == "paper-triangle")
    else {
        panic!("no paper-triangle")
    };
    s.duration_s = 30.0;
    let r = match sim_host::sil::run(&s, &sim_host::sil::RunOptions::default()) {
        Ok(r) => r.summary,
        Err(e) => panic!("run: {e}"),
    };
    let names: Vec<&str> = r.beams.iter().map(|b| b.beam.as_str()).collect();
    assert_eq!(names, ["A->B", "B->A", "A->C", "B->C", "C->A", "C->B"]);
    let links: Vec<&str> = r.links_relative.iter().map(|l| l.link.as_str()).collect();
    assert_eq!(links, ["A-B", "A-C", "B-C"]);
    let worst = r
        .beams
        .iter()
        .max_by(|a, b| a.max_tilt_nrad.total_cmp(&b.max_tilt_nrad));
    assert_eq!(worst.map(|b| b.beam.as_str()), Some(r.worst_beam.as_str()));
    // The classes: the primary's beams, and those of the two that hold.
    let class_max = |own: &[usize]| {
        own.iter()
            .map(|k| r.beams[*k].max_tilt_nrad)
            .fold(0.0, f64::max)
    };
    assert_eq!(r.max_tilt_nrad.primary, class_max(&[0, 2]));
    assert_eq!(r.max_tilt_nrad.secondary, class_max(&[1, 3, 4, 5]));
    let over: u64 = r.beams.iter().map(|b| b.samples_over_limit).sum();
    assert_eq!(over, r.samples_over_limit);
    assert!(r.beams.iter().all(|b| b.max_tilt_nrad > 0.0));

    let mut pair = sim_host::scenario::paper();
    pair.truth.tertiary = Some(pair.truth.secondary.clone());
    match pair.validate() {
        Err(sim_host::scenario::ScenarioError::Invalid { path, .. }) => {
            assert_eq!(path, "truth.tertiary")
        }
        other => panic!("{other:?}"),
    }
}
