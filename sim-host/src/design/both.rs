//! Both information channels at once: rotation phases flown beside a
//! net force (docs/design.md, "The net-force channel").

use super::phase::{largest_fraction, Phase, NOISE_WEIGHT};
use fsw::{AllocationError, Allocator};
use nalgebra::Vector3;
use protocol::ThrusterSpec;

/// Share of the capability along an axis a net force beside a phase's
/// couples may take: the rest is the attitude loop's (at the limit the
/// allocator has to take pitch control from thrusters that would not
/// otherwise fire).
pub(super) const FORCE_SHARE: f64 = 0.95;
/// The rotation phases given a net force at the same time: those at this
/// share of their group, so that the search stays within its budget.
pub(super) const BOTH_SHARE: f64 = 0.98;

/// Least net force a phase flies beside its couples, N: a force the
/// couples leave only a few micro-newtons of room for carries nothing.
const MIN_BOTH_FORCE_N: f64 = 5e-5;

/// Both channels at once (`comcal design --both`): each of the `rotation`
/// phases at [`BOTH_SHARE`] without roll, given a net force along each
/// body axis in turn, as large as every sign corner of its couples and the
/// force still fits the layout, times [`FORCE_SHARE`]. Which thrusters
/// trim the attitude beside the force decides what the attitude response
/// learns (a Z-group thruster trimming pitch puts its noise on the pitch
/// that shows `d_z` under a force along X), so each is offered under three
/// weights: the phase's with one of the two other axes made costly as
/// well, and both other axes costly.
pub(super) fn phases(
    layout: &[ThrusterSpec],
    rotation: &[Phase],
) -> Result<Vec<Phase>, AllocationError> {
    // Beyond any layout's net force; scaled down to what fits.
    const PROBE_N: f64 = 1e-3;
    let mut alloc = Allocator::<f64>::new(layout)?;
    let mut out = Vec::new();
    for p in rotation
        .iter()
        .filter(|p| p.share == BOTH_SHARE && p.amplitude_nm[0] <= 0.0)
    {
        for axis in 0..3usize {
            let others: Vec<usize> = (0..3).filter(|k| *k != axis).collect();
            let mut variants: Vec<[f64; 3]> = others
                .iter()
                .map(|&b| {
                    let mut w = p.noise_weights;
                    w[b] = NOISE_WEIGHT;
                    w
                })
                .collect();
            let mut all = [NOISE_WEIGHT; 3];
            all[axis] = 0.0;
            variants.push(all);
            for (i, w) in variants.iter().enumerate() {
                if variants.iter().take(i).any(|v| v == w) {
                    continue;
                }
                alloc.set_noise_weights(w);
                // Every sign corner of the couples with the force either way.
                let fits = |g: f64| {
                    (0u32..16).all(|corner| {
                        let sign = |b: u32| if corner & (1 << b) == 0 { 1.0 } else { -1.0 };
                        let t = Vector3::new(
                            sign(0) * p.amplitude_nm[0],
                            sign(1) * p.amplitude_nm[1],
                            sign(2) * p.amplitude_nm[2],
                        );
                        let mut f = Vector3::zeros();
                        f[axis] = sign(3) * g * PROBE_N;
                        alloc.fits(&f, &t).unwrap_or(false)
                    })
                };
                let force = largest_fraction(30, fits) * PROBE_N * FORCE_SHARE;
                if force < MIN_BOTH_FORCE_N {
                    continue;
                }
                let mut force_n = [0.0; 3];
                force_n[axis] = force;
                out.push(Phase {
                    force_n,
                    noise_weights: *w,
                    ..*p
                });
            }
        }
    }
    Ok(out)
}
