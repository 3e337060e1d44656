//! Network impairments on a follower's subscription to its parent's state: fixed delay, jitter,
//! loss (Bernoulli or Gilbert-Elliott bursts), in-order delivery or reordering; and what the
//! follower does without fresh data (hold the last state, or dead-reckon it forward).
//!
//! Every step k the parent's state of step k is "sent" on the link. Its fate is decided at once,
//! from draws of a counter-based generator keyed by `(seed, link, step, stream)`, so a run with
//! impairments is bit-identical across repetitions and between the in-process and multi-process
//! runs, and no draw depends on the wall clock or on the order processes run in:
//!
//! ```text
//! dropped   <=> u_loss(k) < p_loss(state_k)                 (Gilbert-Elliott: state_k from a Markov chain)
//! delivered at d_k = k + max(0, round(delay + jitter(k)))   (capped at k + max_delay)
//! in order: d_k = max(d_k, d_{k-1})                         (a message never overtakes an earlier one)
//! ```
//! The follower holds the newest state (by send step) delivered so far; its age is `k - sent`.

use ipc_types::plant_to_agents::RobotState;
use serde::{Deserialize, Serialize};

/// Sentinel fate of a dropped message.
pub const DROPPED: u64 = u64::MAX;

/// Random extra delay of each message, in steps, added to the fixed delay; the total delay is
/// truncated at zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Jitter {
    /// No jitter.
    #[default]
    None,
    /// Uniform on `[0, max]` steps.
    Uniform {
        /// Largest extra delay [steps].
        max: f64,
    },
    /// Normal with mean 0 and standard deviation `std` steps (total delay truncated at zero).
    Normal {
        /// Standard deviation [steps].
        std: f64,
    },
    /// Pareto (Lomax, heavy tail) `scale ((1-u)^(-1/shape) - 1)` steps, mean `scale/(shape-1)`.
    Pareto {
        /// Scale [steps].
        scale: f64,
        /// Tail index (> 1 for a finite mean).
        shape: f64,
    },
}

/// Which messages are lost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Loss {
    /// Nothing is lost.
    #[default]
    None,
    /// Each message is lost independently with probability `p`.
    Bernoulli {
        /// Loss probability.
        p: f64,
    },
    /// Gilbert-Elliott burst loss: a good and a bad state with their own loss rates; per message
    /// the state moves good to bad with probability `p_gb` and bad to good with `p_bg`.
    /// Stationary P(bad) = p_gb/(p_gb + p_bg); mean bad sojourn 1/p_bg messages.
    GilbertElliott {
        /// P(good -> bad) per message.
        p_gb: f64,
        /// P(bad -> good) per message.
        p_bg: f64,
        /// Loss probability in the good state.
        loss_good: f64,
        /// Loss probability in the bad state.
        loss_bad: f64,
    },
}

/// What a follower does with a parent state that is not fresh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Stale {
    /// Use the last received state as it is.
    #[default]
    Hold,
    /// Predict the parent forward over the state's age from its pose and velocities (unicycle
    /// arc at constant v, w).
    Predict,
}

/// The impairments of one link, as plain data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LinkModel {
    /// Fixed delay [steps].
    pub delay: u64,
    /// Random extra delay.
    pub jitter: Jitter,
    /// Loss model.
    pub loss: Loss,
    /// Allow a message to overtake an earlier one (false: in-order delivery).
    pub reorder: bool,
    /// No message is delayed more than this [steps] (bounds the receive buffer).
    pub max_delay: u64,
}

impl LinkModel {
    /// True when the link changes nothing (no delay, jitter or loss).
    pub fn is_ideal(&self) -> bool {
        self.delay == 0 && self.jitter == Jitter::None && self.loss == Loss::None
    }
}

/// SplitMix64's finaliser: a bijective 64-bit mix with full avalanche.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform draw in [0, 1) keyed by `(seed, link, step, stream)`: a counter-based generator, so
/// every draw is a pure function of its key.
#[inline]
pub fn uniform(seed: u64, link: u64, step: u64, stream: u64) -> f64 {
    let mut h = mix(seed ^ 0x9e37_79b9_7f4a_7c15);
    h = mix(h ^ link.wrapping_mul(0xd6e8_feb8_6659_fd93));
    h = mix(h ^ step);
    h = mix(h ^ stream.wrapping_mul(0xa076_1d64_78bd_642f));
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

const STREAM_LOSS: u64 = 1;
const STREAM_STATE: u64 = 2;
const STREAM_JITTER: u64 = 3;
const STREAM_JITTER2: u64 = 4;

/// A standard normal draw (Box-Muller on two keyed uniforms).
fn normal(seed: u64, link: u64, step: u64) -> f64 {
    let u1 = 1.0 - uniform(seed, link, step, STREAM_JITTER);
    let u2 = uniform(seed, link, step, STREAM_JITTER2);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The receiving end of one link: decides each message's fate and holds the newest delivered.
#[derive(Debug, Clone)]
pub struct LinkReceiver {
    model: LinkModel,
    seed: u64,
    link: u64,
    /// Ring of the newest message per delivery step: `(deliver, sent, state)`.
    ring: Vec<(u64, u64, RobotState)>,
    held: Option<(u64, RobotState)>,
    bad: bool,
    last_deliver: u64,
    /// Every message sent is dropped (an outage event).
    outage: bool,
}

/// The receive ring of `model` cannot be allocated (see [`LinkReceiver::buffer_bytes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "the link's receive buffer of {slots} slots ({bytes} bytes, from a delay of up to {delay} \
     steps) cannot be allocated"
)]
pub struct BufferError {
    /// Slots the ring needs, `max(delay, max_delay) + 1`.
    pub slots: u64,
    /// Bytes it needs.
    pub bytes: u128,
    /// The larger of the fixed delay and `max_delay` [steps].
    pub delay: u64,
}

impl LinkReceiver {
    /// Bytes of one slot of the receive ring: `(deliver, sent, state)`.
    pub const SLOT_BYTES: usize = std::mem::size_of::<(u64, u64, RobotState)>();

    /// Slots of the receive ring of `model`: one per step a message may be in flight,
    /// `max(delay, max_delay) + 1` (a scenario cuts both at the run's steps + 1).
    pub fn ring_slots(model: &LinkModel) -> u64 {
        model.delay.max(model.max_delay).saturating_add(1)
    }

    /// Bytes of the receive ring of `model`: `ring_slots * SLOT_BYTES`.
    pub fn buffer_bytes(model: &LinkModel) -> u128 {
        u128::from(Self::ring_slots(model)) * Self::SLOT_BYTES as u128
    }

    /// The receiver of link `link` (the follower's robot id) for a run with `seed`.
    ///
    /// # Panics
    /// When the receive ring cannot be allocated; [`LinkReceiver::try_new`] returns that instead.
    pub fn new(model: LinkModel, seed: u64, link: u64) -> Self {
        Self::try_new(model, seed, link).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The receiver of link `link` for a run with `seed`, or why its receive ring cannot be
    /// allocated (too large for the address space or refused by the allocator), never an abort.
    pub fn try_new(model: LinkModel, seed: u64, link: u64) -> Result<Self, BufferError> {
        Self::try_with_slots(model, Self::ring_slots(&model), seed, link)
    }

    /// [`LinkReceiver::try_new`] with a ring of `slots` (at least `ring_slots(&model)`): room for
    /// the longer delays of models a schedule switches to later ([`LinkReceiver::set_model`]).
    pub fn try_with_slots(
        model: LinkModel,
        slots: u64,
        seed: u64,
        link: u64,
    ) -> Result<Self, BufferError> {
        let slots = slots.max(Self::ring_slots(&model));
        let err = BufferError {
            slots,
            bytes: u128::from(slots) * Self::SLOT_BYTES as u128,
            delay: slots - 1,
        };
        let cap = usize::try_from(slots).map_err(|_| err)?;
        let mut ring = Vec::new();
        ring.try_reserve_exact(cap).map_err(|_| err)?;
        ring.resize(cap, (DROPPED, 0, RobotState::default()));
        Ok(Self {
            model,
            seed,
            link,
            ring,
            held: None,
            bad: false,
            last_deliver: 0,
            outage: false,
        })
    }

    /// Messages sent from now on follow `model`; those in flight keep their delivery step.
    ///
    /// # Panics
    /// If `model` needs more ring slots than the receiver was built with.
    pub fn set_model(&mut self, model: LinkModel) {
        assert!(
            Self::ring_slots(&model) <= self.ring.len() as u64,
            "the receive ring was sized for every model of the schedule"
        );
        self.model = model;
    }

    /// The link starts again at step `k` (its sender changed: a re-parenting): every message
    /// still in flight is dropped and, as at the start of a run, the follower holds the first
    /// state it is given until a newer one arrives. The loss model's channel state is kept.
    pub fn restart(&mut self, k: u64) {
        for slot in &mut self.ring {
            slot.0 = DROPPED;
        }
        self.held = None;
        self.last_deliver = k;
    }

    /// `true`: every message sent from now on is dropped (no draw is taken); `false`: the model
    /// decides again.
    pub fn set_outage(&mut self, outage: bool) {
        self.outage = outage;
    }

    /// The fate of the message sent at step `k`: its delivery step, or [`DROPPED`].
    #[inline]
    pub fn fate(&mut self, k: u64) -> u64 {
        if self.outage {
            return DROPPED;
        }
        let m = &self.model;
        let p = match m.loss {
            Loss::None => 0.0,
            Loss::Bernoulli { p } => p,
            Loss::GilbertElliott {
                p_gb,
                p_bg,
                loss_good,
                loss_bad,
            } => {
                let u = uniform(self.seed, self.link, k, STREAM_STATE);
                self.bad = if self.bad { u >= p_bg } else { u < p_gb };
                if self.bad { loss_bad } else { loss_good }
            }
        };
        if p > 0.0 && uniform(self.seed, self.link, k, STREAM_LOSS) < p {
            return DROPPED;
        }
        let extra = match m.jitter {
            Jitter::None => 0.0,
            Jitter::Uniform { max } => max * uniform(self.seed, self.link, k, STREAM_JITTER),
            Jitter::Normal { std } => std * normal(self.seed, self.link, k),
            Jitter::Pareto { scale, shape } => {
                let u = uniform(self.seed, self.link, k, STREAM_JITTER);
                scale * ((1.0 - u).powf(-1.0 / shape) - 1.0)
            }
        };
        // A degenerate distribution (scale 0 with an infinite tail) must not erase the delay.
        let extra = if extra.is_finite() { extra } else { 0.0 };
        // The model's own cap (the ring may be larger, for a later model of a schedule).
        let cap = m.delay.max(m.max_delay) as f64;
        let delay = (m.delay as f64 + extra).round().clamp(0.0, cap) as u64;
        let mut d = k + delay;
        if !m.reorder {
            d = d.max(self.last_deliver);
        }
        self.last_deliver = d;
        d
    }

    /// Sends the parent's state of step `k` and returns the state the follower holds at step
    /// `k`, its age in steps, and the fate of the message just sent.
    ///
    /// While the model is ideal (no delay, jitter or loss), no outage is on and nothing sent
    /// before is due later than `k`, the message arrives at once and is the newest: the
    /// follower holds it at age 0, exactly as the ring would say, without the ring. Messages
    /// still in the ring are then due at earlier steps and are never delivered, as in the ring's
    /// own path, where the newer message of the same step replaces them. So a link that only
    /// events make non-ideal costs its ring only while it is.
    #[inline]
    pub fn step(&mut self, k: u64, parent: &RobotState) -> (RobotState, u64, u64) {
        if self.model.is_ideal() && !self.outage && self.last_deliver <= k {
            self.held = Some((k, *parent));
            self.last_deliver = k;
            return (*parent, 0, k);
        }
        self.step_ring(k, parent)
    }

    /// [`LinkReceiver::step`] through the receive ring, for any model.
    #[inline]
    fn step_ring(&mut self, k: u64, parent: &RobotState) -> (RobotState, u64, u64) {
        if self.held.is_none() {
            // Before anything arrives the follower knows its parent's initial state.
            self.held = Some((k, *parent));
        }
        let fate = self.fate(k);
        let cap = self.ring.len() as u64;
        if fate != DROPPED {
            let slot = &mut self.ring[(fate % cap) as usize];
            if slot.0 != fate || slot.1 < k {
                *slot = (fate, k, *parent);
            }
        }
        let slot = self.ring[(k % cap) as usize];
        if slot.0 == k {
            if self.held.is_none_or(|(sent, _)| slot.1 >= sent) {
                self.held = Some((slot.1, slot.2));
            }
            self.ring[(k % cap) as usize].0 = DROPPED;
        }
        let (sent, s) = self.held.expect("set above");
        (s, k - sent, fate)
    }
}

/// The parent's state predicted `age` steps of `dt` [s] forward along a unicycle arc at its
/// held `(v, w)`.
#[inline]
pub fn predict(s: &RobotState, age: u64, dt: f64) -> RobotState {
    if age == 0 {
        return *s;
    }
    let tau = age as f64 * dt;
    let th1 = s.theta + s.w * tau;
    let (x, y) = if s.w.abs() > 1e-9 {
        let r = s.v / s.w;
        (
            s.x + r * (th1.sin() - s.theta.sin()),
            s.y - r * (th1.cos() - s.theta.cos()),
        )
    } else {
        (
            s.x + s.v * tau * s.theta.cos(),
            s.y + s.v * tau * s.theta.sin(),
        )
    };
    RobotState {
        x,
        y,
        theta: crate::wrap(th1),
        ..*s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn no_delay_exceeds_the_receive_ring() {
        // A ring of 4 slots (max_delay 3) and jitter of up to 50 steps: every delay is clamped
        // to 3, the last slot, and most reach it.
        let model = LinkModel {
            delay: 2,
            max_delay: 3,
            jitter: Jitter::Uniform { max: 50.0 },
            reorder: true,
            ..LinkModel::default()
        };
        let delays: Vec<u64> = run(model, 5, 2000)
            .iter()
            .enumerate()
            .map(|(k, &f)| f - k as u64)
            .collect();
        assert!(delays.iter().all(|&d| d <= 3), "{delays:?}");
        assert!(delays.iter().filter(|&&d| d == 3).count() > 1800);
    }

    #[test]
    fn the_follower_holds_the_newest_message_delivered_so_far() {
        // A reordering, lossy link with jitter: messages overtake each other and several fall
        // due at the same step. The parent's x is its step, so the held state names its message.
        let model = LinkModel {
            delay: 3,
            max_delay: 12,
            jitter: Jitter::Uniform { max: 9.0 },
            loss: Loss::Bernoulli { p: 0.2 },
            reorder: true,
        };
        let n = 3000u64;
        let fates = run(model, 9, n);
        let mut r = LinkReceiver::new(model, 9, 7);
        let mut same_step = 0;
        for k in 0..n {
            let parent = RobotState {
                x: k as f64,
                ..RobotState::default()
            };
            let (held, age, fate) = r.step(k, &parent);
            assert_eq!(fate, fates[k as usize]);
            // The newest message sent at or before k and delivered by k (step 0's state is
            // known from the start).
            let newest = (0..=k).rev().find(|&j| fates[j as usize] <= k).unwrap_or(0);
            assert_eq!((held.x, age), (newest as f64, k - newest), "step {k}");
            if fate != DROPPED && (0..k).any(|j| fates[j as usize] == fate) {
                same_step += 1;
            }
        }
        // The case the ring's slot rule decides happened often.
        assert!(same_step > 100, "{same_step}");
    }

    #[test]
    fn a_link_is_ideal_only_without_delay_jitter_and_loss() {
        let ideal = LinkModel::default();
        assert!(ideal.is_ideal());
        // Reordering alone changes nothing when nothing is delayed.
        assert!(
            LinkModel {
                reorder: true,
                ..ideal
            }
            .is_ideal()
        );
        for impaired in [
            LinkModel { delay: 1, ..ideal },
            LinkModel {
                jitter: Jitter::Uniform { max: 2.0 },
                ..ideal
            },
            LinkModel {
                loss: Loss::Bernoulli { p: 0.1 },
                ..ideal
            },
        ] {
            assert!(!impaired.is_ideal(), "{impaired:?}");
        }
    }

    #[test]
    fn a_receive_ring_too_large_to_allocate_is_an_error_not_an_abort() {
        let model = LinkModel {
            delay: 1 << 50,
            ..LinkModel::default()
        };
        assert_eq!(LinkReceiver::ring_slots(&model), (1 << 50) + 1);
        let e = LinkReceiver::try_new(model, 1, 1).unwrap_err();
        assert_eq!(e.bytes, ((1u128 << 50) + 1) * 72);
        assert!(
            e.to_string().contains("of up to 1125899906842624 steps"),
            "{e}"
        );
        let huge = LinkModel {
            max_delay: u64::MAX,
            ..model
        };
        assert_eq!(LinkReceiver::ring_slots(&huge), u64::MAX);
        assert!(LinkReceiver::try_new(huge, 1, 1).is_err());
    }

    #[test]
    fn the_ideal_shortcut_gives_what_the_ring_gives_whatever_the_models_before_and_after() {
        let delayed = LinkModel {
            delay: 7,
            max_delay: 20,
            jitter: Jitter::Uniform { max: 9.0 },
            loss: Loss::Bernoulli { p: 0.2 },
            ..LinkModel::default()
        };
        for reorder in [false, true] {
            let delayed = LinkModel { reorder, ..delayed };
            let slots = LinkReceiver::ring_slots(&delayed);
            let mut fast = LinkReceiver::try_with_slots(LinkModel::default(), slots, 3, 2).unwrap();
            let mut ring = fast.clone();
            for k in 0..3_000u64 {
                // Ideal, delayed, an outage and ideal again, in phases of uneven length.
                let phase = (k / 137) % 4;
                for r in [&mut fast, &mut ring] {
                    r.set_model(if phase == 1 {
                        delayed
                    } else {
                        LinkModel::default()
                    });
                    r.set_outage(phase == 2);
                }
                let parent = RobotState {
                    x: k as f64,
                    ..RobotState::default()
                };
                assert_eq!(
                    fast.step(k, &parent),
                    ring.step_ring(k, &parent),
                    "step {k}, reorder {reorder}"
                );
            }
        }
    }

    fn run(model: LinkModel, seed: u64, n: u64) -> Vec<u64> {
        let mut r = LinkReceiver::new(model, seed, 7);
        (0..n).map(|k| r.fate(k)).collect()
    }

    /// Half-width of a two-sided 99.9 % normal-approximation interval: z = 3.29.
    const Z999: f64 = 3.29;

    #[test]
    fn bernoulli_loss_rate_is_within_its_binomial_interval() {
        let n = 100_000u64;
        for p in [0.01, 0.1, 0.3] {
            let fates = run(
                LinkModel {
                    loss: Loss::Bernoulli { p },
                    ..LinkModel::default()
                },
                42,
                n,
            );
            let lost = fates.iter().filter(|&&f| f == DROPPED).count() as f64;
            let half = Z999 * (p * (1.0 - p) / n as f64).sqrt();
            let rate = lost / n as f64;
            assert!(
                (rate - p).abs() < half,
                "p = {p}: rate {rate} outside +-{half}"
            );
        }
    }

    #[test]
    fn gilbert_elliott_bursts_and_stationary_loss_match_theory() {
        // loss only in the bad state: loss bursts are the bad sojourns, geometric with mean 1/p_bg.
        let (p_gb, p_bg) = (0.02, 0.25);
        let n = 400_000u64;
        let fates = run(
            LinkModel {
                loss: Loss::GilbertElliott {
                    p_gb,
                    p_bg,
                    loss_good: 0.0,
                    loss_bad: 1.0,
                },
                ..LinkModel::default()
            },
            3,
            n,
        );
        let lost = fates.iter().filter(|&&f| f == DROPPED).count() as f64;
        let pi_bad = p_gb / (p_gb + p_bg);
        let rate = lost / n as f64;
        // Bursts make samples correlated: the variance of the mean is inflated by about
        // (1 + rho)/(1 - rho) with rho = 1 - p_gb - p_bg; the interval below accounts for it.
        let rho = 1.0 - p_gb - p_bg;
        let half = Z999 * (pi_bad * (1.0 - pi_bad) / n as f64 * (1.0 + rho) / (1.0 - rho)).sqrt();
        assert!(
            (rate - pi_bad).abs() < half,
            "stationary loss {rate} vs {pi_bad} +- {half}"
        );
        let mut bursts = Vec::new();
        let mut run_len = 0u64;
        for &f in &fates {
            if f == DROPPED {
                run_len += 1;
            } else if run_len > 0 {
                bursts.push(run_len as f64);
                run_len = 0;
            }
        }
        let m = bursts.len() as f64;
        let mean = bursts.iter().sum::<f64>() / m;
        let want = 1.0 / p_bg;
        // Geometric: variance (1-p)/p^2.
        let half = Z999 * ((1.0 - p_bg) / (p_bg * p_bg) / m).sqrt();
        assert!(
            (mean - want).abs() < half,
            "mean burst {mean} vs {want} +- {half}"
        );
    }

    /// Mean and standard deviation of the delays `fate(k) - k` [steps] of `n` messages on a
    /// lossless link that may reorder (so every delay is the drawn one, not pushed back behind an
    /// earlier message).
    fn delay_moments(model: LinkModel, n: u64) -> (f64, f64, Vec<u64>) {
        let model = LinkModel {
            reorder: true,
            ..model
        };
        let d: Vec<u64> = run(model, 11, n)
            .iter()
            .enumerate()
            .map(|(k, &f)| f - k as u64)
            .collect();
        let mean = d.iter().sum::<u64>() as f64 / n as f64;
        let var = d.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        (mean, var.sqrt(), d)
    }

    /// Checks a sample's mean and standard deviation against a distribution's `mean`, `std`
    /// and kurtosis `kurt` (E(X - mu)^4 / sigma^4). The delay is rounded to whole steps, which
    /// adds variance 1/12 (Sheppard) and leaves the mean alone to well below the tolerances.
    /// Tolerances: 3.29 standard errors (two-sided 99.9 %) of the mean, sigma/sqrt(n), and of the
    /// standard deviation, sigma sqrt((kurt - 1)/(4 n)), plus 1 % of sigma for the rounding.
    fn assert_moments(what: &str, (mean, std, n): (f64, f64, u64), want: (f64, f64, f64)) {
        let (mu, sigma, kurt) = want;
        let sigma = (sigma * sigma + 1.0 / 12.0).sqrt();
        let n = n as f64;
        let tol_mean = Z999 * sigma / n.sqrt() + 0.01 * sigma;
        let tol_std = Z999 * sigma * ((kurt - 1.0) / (4.0 * n)).sqrt() + 0.01 * sigma;
        assert!(
            (mean - mu).abs() < tol_mean,
            "{what}: mean delay {mean} vs {mu} +- {tol_mean}"
        );
        assert!(
            (std - sigma).abs() < tol_std,
            "{what}: delay std {std} vs {sigma} +- {tol_std}"
        );
    }

    #[test]
    fn uniform_jitter_has_the_mean_and_spread_of_its_parameters() {
        let n = 200_000;
        for (delay, max) in [(10, 20.0), (0, 60.0)] {
            let (mean, std, d) = delay_moments(
                LinkModel {
                    delay,
                    jitter: Jitter::Uniform { max },
                    max_delay: 200,
                    ..LinkModel::default()
                },
                n,
            );
            // U[delay, delay + max]: mean delay + max/2, variance max^2/12, kurtosis 9/5.
            let want = (delay as f64 + max / 2.0, max / 12f64.sqrt(), 1.8);
            assert_moments("uniform", (mean, std, n), want);
            assert_eq!(*d.iter().min().unwrap(), delay);
            assert_eq!(*d.iter().max().unwrap(), delay + max as u64);
        }
    }

    #[test]
    fn normal_jitter_has_the_mean_and_spread_of_its_parameters() {
        let n = 200_000;
        for (delay, std) in [(50, 10.0), (100, 3.0)] {
            // Truncation at 0 and at max_delay is 5 sigma away or more: negligible.
            let m = LinkModel {
                delay,
                jitter: Jitter::Normal { std },
                max_delay: 400,
                ..LinkModel::default()
            };
            let (mean, sd, d) = delay_moments(m, n);
            assert_moments("normal", (mean, sd, n), (delay as f64, std, 3.0));
            // Symmetric: as many messages early as late.
            let early = d.iter().filter(|&&x| x < delay).count() as f64;
            let late = d.iter().filter(|&&x| x > delay).count() as f64;
            let half = Z999 * (early + late).sqrt();
            assert!((early - late).abs() < half, "{early} early, {late} late");
        }
    }

    #[test]
    fn pareto_jitter_has_the_mean_spread_and_tail_of_its_parameters() {
        let n = 400_000;
        // shape 5: finite moments up to the fourth, so the sample std converges; the cap
        // (10 000 steps) is (1 + 10000/200)^-5, about 3e-9, out in the tail.
        let (delay, scale, shape) = (5u64, 200.0, 5.0);
        let (mean, std, d) = delay_moments(
            LinkModel {
                delay,
                jitter: Jitter::Pareto { scale, shape },
                max_delay: 10_000,
                ..LinkModel::default()
            },
            n,
        );
        // Lomax: mean scale/(a-1), variance scale^2 a/((a-1)^2 (a-2)),
        // kurtosis 3 + 6 (a^3 + a^2 - 6a - 2)/(a (a-3) (a-4)).
        let a: f64 = shape;
        let mu = scale / (a - 1.0);
        let sigma = scale * (a / ((a - 1.0).powi(2) * (a - 2.0))).sqrt();
        let kurt = 3.0 + 6.0 * (a.powi(3) + a * a - 6.0 * a - 2.0) / (a * (a - 3.0) * (a - 4.0));
        assert_moments("pareto", (mean, std, n), (delay as f64 + mu, sigma, kurt));
        // The tail: P(extra > x) = (1 + x/scale)^-shape, at x = 2 and 5 scales.
        for x in [400u64, 1000] {
            let p = (1.0 + x as f64 / scale).powf(-shape);
            let got = d.iter().filter(|&&v| v > delay + x).count() as f64 / n as f64;
            let half = Z999 * (p * (1.0 - p) / n as f64).sqrt() + 1e-4 * p;
            assert!(
                (got - p).abs() < half,
                "P(extra > {x}) = {got} vs {p} +- {half}"
            );
        }
    }

    #[test]
    fn the_fault_generator_gives_the_published_draws_for_a_fixed_key() {
        // Golden values, recorded from the generator as it is: a refactor that changes any draw
        // changes every published experiment with impairments, and must fail here.
        let (seed, link, step) = (20_240_611_u64, 3_u64, 123_456_u64);
        let u = uniform(seed, link, step, STREAM_LOSS);
        // The generator's 53 bits, exactly (u is k / 2^53).
        let bits = (u * (1u64 << 53) as f64) as u64;
        assert_eq!(bits, GOLDEN_BITS);
        assert_eq!(u.to_bits(), GOLDEN_U.to_bits(), "{u:e}");
        let z = normal(seed, link, step);
        assert_eq!(z.to_bits(), GOLDEN_NORMAL.to_bits(), "{z:e}");
        let mut r = LinkReceiver::new(
            LinkModel {
                delay: 7,
                jitter: Jitter::Pareto {
                    scale: 3.0,
                    shape: 2.5,
                },
                loss: Loss::Bernoulli { p: 0.2 },
                reorder: true,
                max_delay: 500,
            },
            seed,
            link,
        );
        let fates: Vec<u64> = (step..step + 8).map(|k| r.fate(k)).collect();
        assert_eq!(fates, GOLDEN_FATES);
    }

    /// Recorded at commit 6c0e0a5 (the generator of every experiment published so far).
    const GOLDEN_BITS: u64 = 1_697_585_001_311_713;
    const GOLDEN_U: f64 = 0.18846979547145903;
    const GOLDEN_NORMAL: f64 = 0.39564472011857155;
    const GOLDEN_FATES: [u64; 8] = [
        DROPPED, 123_466, 123_465, 123_466, 123_467, 123_470, 123_472, DROPPED,
    ];

    #[test]
    fn fixed_delay_is_exact_in_steps() {
        let mut r = LinkReceiver::new(
            LinkModel {
                delay: 40,
                ..LinkModel::default()
            },
            1,
            1,
        );
        for k in 0..1000u64 {
            let s = RobotState {
                x: k as f64,
                ..RobotState::default()
            };
            let (held, age, fate) = r.step(k, &s);
            assert_eq!(fate, k + 40);
            if k >= 40 {
                assert_eq!(age, 40);
                assert_eq!(held.x, (k - 40) as f64);
            } else {
                assert_eq!(held.x, 0.0);
            }
        }
    }

    #[test]
    fn a_different_seed_gives_a_different_realisation_and_the_same_seed_the_same() {
        let m = LinkModel {
            loss: Loss::Bernoulli { p: 0.3 },
            jitter: Jitter::Normal { std: 5.0 },
            delay: 10,
            max_delay: 100,
            ..LinkModel::default()
        };
        assert_eq!(run(m, 1, 5000), run(m, 1, 5000));
        assert_ne!(run(m, 1, 5000), run(m, 2, 5000));
    }

    #[test]
    fn dead_reckoning_follows_the_arc() {
        let s = RobotState {
            x: 400.0,
            y: 300.0,
            theta: std::f64::consts::FRAC_PI_2,
            v: 5.0,
            w: 0.025,
            ..RobotState::default()
        };
        // Half a circle of radius 200: from (400, 300) heading +y to (0, 300).
        let steps = (std::f64::consts::PI / 0.025 / 0.0005).round() as u64;
        let p = predict(&s, steps, 0.0005);
        assert!(
            (p.x - 0.0).abs() < 1e-2 && (p.y - 300.0).abs() < 1e-2,
            "{p:?}"
        );
        // A quarter turn (not symmetric about the start, unlike the half circle): to (200, 500)
        // heading -x, turning left.
        let p = predict(&s, steps / 2, 0.0005);
        assert!(
            (p.x - 200.0).abs() < 1e-2 && (p.y - 500.0).abs() < 1e-2,
            "{p:?}"
        );
        assert!(
            (ipc_types::wrap(p.theta) - std::f64::consts::PI).abs() < 1e-4,
            "{p:?}"
        );
        // Straight ahead (w = 0): v tau along the heading.
        let straight = RobotState { w: 0.0, ..s };
        let p = predict(&straight, 2000, 0.0005);
        assert!(
            (p.x - 400.0).abs() < 1e-9 && (p.y - 305.0).abs() < 1e-9,
            "{p:?}"
        );
        // From another heading (cos and sin both non-zero): on the circle of radius v/w about
        // its centre, a chord of 2 r sin(dtheta/2), heading advanced by w tau; straight ahead
        // v tau along the heading.
        let s = RobotState { theta: 0.3, ..s };
        let r = s.v / s.w;
        let (cx, cy) = (s.x - r * s.theta.sin(), s.y + r * s.theta.cos());
        let dth = s.w * 1000.0 * 0.0005;
        let p = predict(&s, 1000, 0.0005);
        assert!(((p.x - cx).hypot(p.y - cy) - r).abs() < 1e-6, "{p:?}");
        assert!(((p.x - s.x).hypot(p.y - s.y) - 2.0 * r * (dth / 2.0).sin()).abs() < 1e-6);
        assert!((p.theta - (s.theta + dth)).abs() < 1e-9, "{p:?}");
        let p = predict(&RobotState { w: 0.0, ..s }, 4000, 0.0005);
        assert!((p.x - (400.0 + 10.0 * 0.3f64.cos())).abs() < 1e-9, "{p:?}");
        assert!((p.y - (300.0 + 10.0 * 0.3f64.sin())).abs() < 1e-9, "{p:?}");
    }

    proptest! {
        /// No message is delivered before it was sent, none twice, and in-order links never
        /// deliver an older message after a newer one.
        #[test]
        fn link_never_delivers_early_or_twice(
            seed in 0u64..1000, delay in 0u64..50, std in 0.0f64..30.0, p in 0.0f64..0.5, reorder: bool,
        ) {
            let m = LinkModel {
                delay,
                jitter: Jitter::Normal { std },
                loss: Loss::Bernoulli { p },
                reorder,
                max_delay: 200,
            };
            let mut r = LinkReceiver::new(m, seed, 3);
            let mut last_sent_held = 0u64;
            let mut prev_fate = 0u64;
            for k in 0..2000u64 {
                let s = RobotState { x: k as f64, ..RobotState::default() };
                let (held, age, fate) = r.step(k, &s);
                prop_assert!(fate == DROPPED || fate >= k);
                if fate != DROPPED && !reorder {
                    prop_assert!(fate >= prev_fate);
                    prev_fate = fate;
                }
                let sent = held.x as u64;
                prop_assert_eq!(sent + age, k);
                // The held message only moves forward in send time.
                prop_assert!(sent >= last_sent_held);
                last_sent_held = sent;
            }
        }
    }
}
