//! The link between a spacecraft and its flight software as the truth
//! flies it when a `link_noise` fault is on (see [`crate::truth::faults`]):
//! frames lost, bits flipped, frames duplicated, frames held back behind
//! the next one, both ways; and when a `command_loss` fault is on, every
//! reply of the flight software lost while it lasts.
//!
//! A direction carries one burst per control step: the sensor frame (with
//! a configuration frame before it when one is sent) up, the flight
//! software's whole reply (command, estimate, fault report) down. Each
//! burst is lost, corrupted, duplicated or held back as one, as a UART
//! transfer between two ends that each send once per step would be; the
//! bit flips fall on bytes one by one. Every fault draws from its own
//! stream `fault.<index>`, the same number of draws per burst whatever
//! happens, so that the draws do not depend on the flight software's
//! answers.

use rand::RngExt;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::truth::faults::{FaultKind, FaultSpec, Spacecraft};

/// What one direction of a link did to its bursts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DirectionCounts {
    /// Bursts given to the link.
    pub bursts: u64,
    /// Lost.
    pub lost: u64,
    /// Delivered with at least one bit flipped.
    pub corrupted: u64,
    /// Delivered twice.
    pub duplicated: u64,
    /// Held back and delivered after the next one.
    pub reordered: u64,
}

/// What a link did, both ways.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkCounts {
    /// Simulator to flight software.
    pub up: DirectionCounts,
    /// Flight software to simulator.
    pub down: DirectionCounts,
}

/// The probabilities of one `link_noise` fault.
#[derive(Debug, Clone, Copy)]
struct Noise {
    spec: FaultSpec,
    loss: f64,
    flip: f64,
    duplicate: f64,
    reorder: f64,
}

/// One direction: the burst held back, if any.
#[derive(Debug, Default)]
struct Direction {
    held: Option<Vec<u8>>,
    counts: DirectionCounts,
}

/// The link of one spacecraft.
#[derive(Debug, Default)]
pub(crate) struct LinkChannel {
    faults: Vec<(Noise, Pcg64)>,
    /// The `command_loss` faults: every reply lost while one is active.
    outages: Vec<FaultSpec>,
    up: Direction,
    down: Direction,
}

impl LinkChannel {
    /// The `link_noise` faults of `all` on spacecraft `which`, each with its
    /// stream `rng(i)` for its index `i` in the list, and its
    /// `command_loss` faults.
    pub(crate) fn new(all: &[FaultSpec], which: Spacecraft, rng: impl Fn(usize) -> Pcg64) -> Self {
        let faults = all
            .iter()
            .enumerate()
            .filter(|(_, f)| f.spacecraft == which)
            .filter_map(|(i, f)| match f.kind {
                FaultKind::LinkNoise {
                    loss,
                    bit_flip_per_byte,
                    duplicate,
                    reorder,
                } => Some((
                    Noise {
                        spec: *f,
                        loss,
                        flip: bit_flip_per_byte,
                        duplicate,
                        reorder,
                    },
                    rng(i),
                )),
                _ => None,
            })
            .collect();
        let outages = all
            .iter()
            .filter(|f| f.spacecraft == which && f.kind == FaultKind::CommandLoss)
            .copied()
            .collect();
        Self {
            faults,
            outages,
            ..Self::default()
        }
    }

    /// Whether the link is perfect for the whole run.
    pub(crate) fn is_clean(&self) -> bool {
        self.faults.is_empty() && self.outages.is_empty()
    }

    /// What the link did so far.
    pub(crate) fn counts(&self) -> LinkCounts {
        LinkCounts {
            up: self.up.counts,
            down: self.down.counts,
        }
    }

    /// The bytes the flight software receives when `burst` is sent up at
    /// `t_s`, appended to `out`.
    pub(crate) fn uplink(&mut self, t_s: f64, burst: &[u8], out: &mut Vec<u8>) {
        carry(&mut self.faults, &mut self.up, t_s, burst, out);
    }

    /// The bytes the simulator receives when the flight software answers
    /// `burst` at `t_s`, appended to `out`.
    pub(crate) fn downlink(&mut self, t_s: f64, burst: &[u8], out: &mut Vec<u8>) {
        // The noise draws first, whatever the outage does, so that they do
        // not depend on it; then the outage takes what came through.
        let before = out.len();
        carry(&mut self.faults, &mut self.down, t_s, burst, out);
        if self.outages.iter().any(|f| f.active(t_s)) {
            if out.len() > before {
                // One burst lost (a burst held back and released with it
                // is lost too: the line is down).
                self.down.counts.lost += 1;
            }
            out.truncate(before);
        }
    }
}

/// One burst through every fault active at `t_s`, in list order; a burst
/// held back before comes out after this one (lost or not).
fn carry(
    faults: &mut [(Noise, Pcg64)],
    dir: &mut Direction,
    t_s: f64,
    burst: &[u8],
    out: &mut Vec<u8>,
) {
    dir.counts.bursts += 1;
    let mut bytes = burst.to_vec();
    let (mut lost, mut flipped, mut twice, mut hold) = (false, false, false, false);
    for (n, rng) in faults.iter_mut() {
        if !n.spec.active(t_s) {
            continue;
        }
        // Four draws per burst and one per byte, whatever they decide.
        let [u_loss, u_dup, u_reorder, u_bit]: [f64; 4] =
            [rng.random(), rng.random(), rng.random(), rng.random()];
        lost |= u_loss < n.loss;
        twice |= u_dup < n.duplicate;
        hold |= u_reorder < n.reorder;
        let bit = (u_bit * 8.0) as u32 % 8;
        for b in bytes.iter_mut() {
            let u: f64 = rng.random();
            if u < n.flip {
                *b ^= 1 << bit;
                flipped = true;
            }
        }
    }
    let held_before = dir.held.take();
    if lost {
        dir.counts.lost += 1;
    } else {
        dir.counts.corrupted += u64::from(flipped);
        if hold && held_before.is_none() {
            dir.counts.reordered += 1;
            dir.held = Some(bytes);
        } else {
            out.extend_from_slice(&bytes);
            if twice {
                dir.counts.duplicated += 1;
                out.extend_from_slice(&bytes);
            }
        }
    }
    if let Some(h) = held_before {
        out.extend_from_slice(&h);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(loss: f64, flip: f64, duplicate: f64, reorder: f64) -> Vec<FaultSpec> {
        vec![FaultSpec {
            kind: FaultKind::LinkNoise {
                loss,
                bit_flip_per_byte: flip,
                duplicate,
                reorder,
            },
            spacecraft: Spacecraft::Primary,
            start_s: 10.0,
            duration_s: Some(1e6),
        }]
    }

    fn channel(f: &[FaultSpec]) -> LinkChannel {
        LinkChannel::new(f, Spacecraft::Primary, |i| {
            crate::rng::stream(7, &format!("fault.{i}"))
        })
    }

    #[test]
    fn a_command_loss_loses_every_reply_in_its_window_and_no_sensor_frame() {
        let f = [FaultSpec {
            kind: FaultKind::CommandLoss,
            spacecraft: Spacecraft::Primary,
            start_s: 1.0,
            duration_s: Some(1.0),
        }];
        let mut c = channel(&f);
        assert!(!c.is_clean());
        let (mut up, mut down) = (0, 0);
        for k in 0..30 {
            let t_s = k as f64 * 0.1;
            let mut out = Vec::new();
            c.uplink(t_s, &[1, 0], &mut out);
            up += usize::from(out == [1, 0]);
            out.clear();
            c.downlink(t_s, &[2, 0], &mut out);
            down += usize::from(out == [2, 0]);
        }
        // Steps 1.0 to 1.9 s: ten replies lost, every sensor frame through.
        assert_eq!((up, down), (30, 20));
        let n = c.counts();
        assert_eq!((n.up.lost, n.down.lost, n.down.bursts), (0, 10, 30));
        // On another spacecraft it is a perfect link.
        let other = LinkChannel::new(&f, Spacecraft::Tertiary, |i| {
            crate::rng::stream(7, &format!("fault.{i}"))
        });
        assert!(other.is_clean());
    }

    #[test]
    fn a_clean_link_and_one_before_its_fault_pass_every_byte() {
        let mut c = channel(&noise(0.5, 0.5, 0.5, 0.5));
        let mut out = Vec::new();
        c.uplink(9.9, &[1, 2, 3, 0], &mut out);
        assert_eq!(out, [1, 2, 3, 0]);
        let mut other = channel(&[]);
        assert!(other.is_clean());
        out.clear();
        other.downlink(20.0, &[5, 0], &mut out);
        assert_eq!(out, [5, 0]);
    }

    #[test]
    fn rates_are_the_configured_ones() {
        let mut c = channel(&noise(0.01, 1e-3, 0.02, 0.03));
        let burst = [0x55u8; 100];
        let mut out = Vec::new();
        let n = 100_000u64;
        let mut bytes_out = 0usize;
        for k in 0..n {
            out.clear();
            c.uplink(10.0 + k as f64, &burst, &mut out);
            bytes_out += out.len();
        }
        let up = c.counts().up;
        assert_eq!(up.bursts, n);
        let rate = |x: u64| x as f64 / n as f64;
        // Binomial: 5 sigma of each expected count.
        let close = |got: f64, p: f64| (got - p).abs() < 5.0 * (p / n as f64).sqrt();
        assert!(close(rate(up.lost), 0.01), "{up:?}");
        assert!(close(rate(up.duplicated), 0.02 * 0.99 * 0.97), "{up:?}");
        assert!(close(rate(up.reordered), 0.03 * 0.99 * 0.97), "{up:?}");
        // A burst of 100 bytes at 1e-3 per byte: 1 - 0.999^100.
        assert!(
            close(rate(up.corrupted), 0.99 * (1.0 - 0.999f64.powi(100))),
            "{up:?}"
        );
        // Every burst sent is delivered once, twice or never.
        let delivered = (n - up.lost + up.duplicated) as usize * burst.len();
        assert_eq!(
            bytes_out,
            delivered - c.up.held.as_ref().map_or(0, Vec::len)
        );
    }

    #[test]
    fn a_burst_held_back_comes_after_the_next() {
        let mut c = channel(&noise(0.0, 0.0, 0.0, 1.0));
        let mut out = Vec::new();
        c.uplink(10.0, &[1, 0], &mut out);
        assert!(out.is_empty());
        c.uplink(10.1, &[2, 0], &mut out);
        // The second is not held: one burst at a time is.
        assert_eq!(out, [2, 0, 1, 0]);
    }
}
