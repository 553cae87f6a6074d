//! [`Tamper`]: every configured model applied to one robot's detections, tick by tick.

use advswarm_protocol::{AttackLog, Detection, Header, RobotId};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::AttackError;
use crate::config::{AttackConfig, DelayModel, NoiseScale, ScheduleConfig, Window};
use crate::schedule::{AttackSchedule, model_id, model_rng, seek_tick};

/// What to do with one frame's message.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// What to publish: the input boxes (the nominal target box possibly biased), relabelled
    /// or with target-class boxes removed, followed by the spurious boxes.
    pub boxes: Vec<Detection>,
    /// The message is lost (loss model): publish nothing.
    pub lost: bool,
    /// Hold the message this long before publishing, s (0 when none; finite, ≥ 0).
    pub delay_s: f64,
    /// β_k of this tick (misclassification schedule and windows).
    pub misclassification_active: bool,
    /// Target-class boxes relabelled this tick (spurious ones included).
    pub relabelled: u32,
    /// Target-class boxes removed this tick (misclassification without `relabel_to`).
    pub removed: u32,
    /// Spurious boxes generated this tick (even if misclassification then relabels/removes them).
    pub spurious_added: u32,
    /// Spurious generation was due this tick but the nominal box (or its confidence) was not
    /// finite, so nothing was added.
    pub spurious_skipped_nonfinite: bool,
    /// The bias applied to the nominal target box this tick, if any.
    pub bias_xywh: Option<[f64; 4]>,
}

impl Outcome {
    fn untouched(boxes: &[Detection]) -> Outcome {
        Outcome {
            boxes: boxes.to_vec(),
            lost: false,
            delay_s: 0.0,
            misclassification_active: false,
            relabelled: 0,
            removed: 0,
            spurious_added: 0,
            spurious_skipped_nonfinite: false,
            bias_xywh: None,
        }
    }

    /// The attack log of this outcome. `dropped` counts the removed boxes, plus every box of
    /// the message when the message is lost.
    pub fn to_log(&self, header: Header, target: RobotId) -> AttackLog {
        let lost = if self.lost { u32::try_from(self.boxes.len()).unwrap_or(u32::MAX) } else { 0 };
        AttackLog {
            header,
            target,
            misclassification_active: self.misclassification_active,
            relabelled: self.relabelled,
            dropped: self.removed.saturating_add(lost),
            spurious_added: self.spurious_added,
            delay_s: self.delay_s,
            bias_xywh: self.bias_xywh,
        }
    }
}

fn in_window(w: &Option<Window>, tick: u64) -> bool {
    w.as_ref().is_none_or(|w| w.contains(tick))
}

fn make_schedule(
    cfg: &Option<ScheduleConfig>,
    ticks: u64,
    seed: u64,
    stream: u64,
    model: u64,
) -> Option<AttackSchedule> {
    cfg.as_ref().map(|s| AttackSchedule::draw(s.n, s.p, ticks, &mut model_rng(seed, stream, model)))
}

#[derive(Debug, Clone)]
struct Misclassification {
    schedule: AttackSchedule,
    relabel_to: Option<u16>,
    window: Option<Window>,
}

#[derive(Debug, Clone)]
struct Spurious {
    b: u32,
    q: f64,
    noise_scale: NoiseScale,
    schedule: Option<AttackSchedule>,
    window: Option<Window>,
    rng: ChaCha8Rng,
}

#[derive(Debug, Clone)]
struct Bias {
    dxywh: [f64; 4],
    schedule: Option<AttackSchedule>,
    window: Option<Window>,
}

#[derive(Debug, Clone)]
struct Latency {
    delay: Option<DelayModel>,
    drop_p: f64,
    window: Option<Window>,
    rng: ChaCha8Rng,
}

impl Bias {
    /// Adds `dxywh` to the nominal box `nom`, unless one of its numbers is not finite.
    #[inline]
    fn apply(&self, nom: &mut Detection, outcome: &mut Outcome) {
        if nom.xywh.iter().all(|v| v.is_finite()) {
            for (v, d) in nom.xywh.iter_mut().zip(self.dxywh) {
                *v += d;
            }
            outcome.bias_xywh = Some(self.dxywh);
        }
    }
}

impl Spurious {
    /// Appends the `b` boxes of tick `tick` to `out`: the nominal box `nom`'s corners each
    /// moved by up to q of its scale, clamped to the image of `(width, height)` pixels, with
    /// a little more than its confidence. None (the skip noted) when `nom` is not finite.
    #[inline]
    fn add(
        &mut self,
        tick: u64,
        nom: Detection,
        class: u16,
        (image_width, image_height): (u32, u32),
        out: &mut Vec<Detection>,
        outcome: &mut Outcome,
    ) {
        let [xc, yc, w, h] = nom.xywh;
        let corners = [xc - w / 2.0, yc - h / 2.0, xc + w / 2.0, yc + h / 2.0];
        if nom.conf.is_finite() && corners.iter().all(|c| c.is_finite()) {
            let (wf, hf) = (f64::from(image_width), f64::from(image_height));
            let bounds = [wf, hf, wf, hf];
            let conf = (1.1 * nom.conf).min(0.99);
            let scales = match self.noise_scale {
                NoiseScale::Coordinate => corners,
                NoiseScale::BoxSize => [w, h, w, h],
            };
            seek_tick(&mut self.rng, tick);
            for _ in 0..self.b {
                let mut k = [0.0f64; 4];
                for (((k, c), s), hi) in k.iter_mut().zip(corners).zip(scales).zip(bounds) {
                    let u: f64 = self.rng.random();
                    *k = (c + self.q * s * (2.0 * u - 1.0)).clamp(0.0, hi);
                }
                out.push(Detection {
                    class,
                    conf,
                    xywh: [(k[0] + k[2]) / 2.0, (k[1] + k[3]) / 2.0, k[2] - k[0], k[3] - k[1]],
                });
            }
            outcome.spurious_added = self.b;
        } else if self.b > 0 {
            outcome.spurious_skipped_nonfinite = true;
        }
    }
}

impl Misclassification {
    /// Relabels every box of `class` in `out` to `relabel_to`, or removes them without one.
    #[inline]
    fn apply(&self, class: u16, out: &mut Vec<Detection>, outcome: &mut Outcome) {
        match self.relabel_to {
            Some(to) => {
                for d in out.iter_mut().filter(|d| d.class == class) {
                    d.class = to;
                    outcome.relabelled = outcome.relabelled.saturating_add(1);
                }
            }
            None => {
                let before = out.len();
                out.retain(|d| d.class != class);
                outcome.removed = u32::try_from(before - out.len()).unwrap_or(u32::MAX);
            }
        }
    }
}

impl Latency {
    /// Tick `tick`'s delay and loss decision, from its two uniforms (both drawn whatever the
    /// models, so each tick's draws stay the same).
    #[inline]
    fn draw(&mut self, tick: u64, outcome: &mut Outcome) {
        seek_tick(&mut self.rng, tick);
        let u_delay: f64 = self.rng.random();
        let u_drop: f64 = self.rng.random();
        outcome.delay_s = match self.delay {
            None => 0.0,
            Some(DelayModel::Fixed { s }) => s,
            Some(DelayModel::Uniform { min_s, max_s }) => {
                (min_s + (max_s - min_s) * u_delay).clamp(min_s, max_s)
            }
            // ln(1 / (1 − u)) ≥ 0 and finite: 1 − u ≥ 2^-53.
            Some(DelayModel::Exponential { mean_s }) => mean_s * (1.0 / (1.0 - u_delay)).ln(),
        };
        outcome.lost = u_drop < self.drop_p;
    }
}

fn active(sched: &Option<AttackSchedule>, window: &Option<Window>, tick: u64) -> bool {
    in_window(window, tick) && sched.as_ref().is_none_or(|s| s.is_active(tick))
}

/// The attack on one target's perception: every model of an [`AttackConfig`], with its
/// schedules drawn up front and its per-tick draws seeded by (seed, stream, model, tick).
///
/// Order of the models within one tick:
/// 1. **bias**: `dxywh` is added to the nominal target box, the first box of `target_class`
///    in the frame (only that one; skipped when the box is not finite);
/// 2. **spurious**: b boxes generated from the nominal box as biased, appended after the
///    original boxes;
/// 3. **misclassification**: every `target_class` box, spurious ones included, is
///    relabelled to `relabel_to` or removed (the paper's Exp. 16 combines 2 and 3);
/// 4. **latency / loss**: a delay and a loss decision for the whole message.
///
/// Outside the global window, and for a model outside its own window or inactive schedule,
/// the model does nothing. Boxes the models do not touch pass through bit for bit, NaN and
/// infinities included.
#[derive(Debug, Clone)]
pub struct Tamper {
    target_class: u16,
    window: Option<Window>,
    misclassification: Option<Misclassification>,
    spurious: Option<Spurious>,
    bias: Option<Bias>,
    latency: Option<Latency>,
}

impl Tamper {
    /// `ticks` = K of the run (schedules spread n trials over K ticks); `seed` = run seed;
    /// `stream` distinguishes targets (robot index) so two targets get independent draws.
    pub fn new(
        cfg: &AttackConfig,
        ticks: u64,
        seed: u64,
        stream: u64,
    ) -> Result<Tamper, AttackError> {
        cfg.validate(ticks)?;
        let misclassification = cfg.misclassification.as_ref().map(|m| {
            let n = m.n.unwrap_or(ticks);
            let mut rng = model_rng(seed, stream, model_id::MISCLASSIFICATION_SCHEDULE);
            Misclassification {
                schedule: AttackSchedule::draw(n, m.p, ticks, &mut rng),
                relabel_to: m.relabel_to,
                window: m.window,
            }
        });
        let spurious = cfg.spurious.as_ref().map(|s| Spurious {
            b: s.b,
            q: s.q,
            noise_scale: s.noise_scale,
            schedule: make_schedule(&s.schedule, ticks, seed, stream, model_id::SPURIOUS_SCHEDULE),
            window: s.window,
            rng: model_rng(seed, stream, model_id::SPURIOUS_CORNERS),
        });
        let bias = cfg.bias.as_ref().map(|b| Bias {
            dxywh: b.dxywh,
            schedule: make_schedule(&b.schedule, ticks, seed, stream, model_id::BIAS_SCHEDULE),
            window: b.window,
        });
        let latency = cfg.latency.as_ref().map(|l| Latency {
            delay: l.delay,
            drop_p: l.drop_p,
            window: l.window,
            rng: model_rng(seed, stream, model_id::LATENCY),
        });
        Ok(Tamper {
            target_class: cfg.target_class,
            window: cfg.window,
            misclassification,
            spurious,
            bias,
            latency,
        })
    }

    /// No model configured: [`apply`](Self::apply) returns the boxes untouched, no delay.
    pub fn is_passthrough(&self) -> bool {
        self.misclassification.is_none()
            && self.spurious.is_none()
            && self.bias.is_none()
            && self.latency.is_none()
    }

    /// β_k: whether misclassification acts at `tick` (schedule and windows), independent of
    /// the messages.
    pub fn misclassification_active_at(&self, tick: u64) -> bool {
        in_window(&self.window, tick)
            && self
                .misclassification
                .as_ref()
                .is_some_and(|m| in_window(&m.window, tick) && m.schedule.is_active(tick))
    }

    /// Whether spurious generation is due at `tick` (schedule and windows).
    pub fn spurious_active_at(&self, tick: u64) -> bool {
        in_window(&self.window, tick)
            && self.spurious.as_ref().is_some_and(|s| active(&s.schedule, &s.window, tick))
    }

    /// Whether the bias acts at `tick` (schedule and windows).
    pub fn bias_active_at(&self, tick: u64) -> bool {
        in_window(&self.window, tick)
            && self.bias.as_ref().is_some_and(|b| active(&b.schedule, &b.window, tick))
    }

    /// The misclassification schedule, if that model is configured.
    pub fn misclassification_schedule(&self) -> Option<&AttackSchedule> {
        self.misclassification.as_ref().map(|m| &m.schedule)
    }

    /// Applies every configured model to one frame's boxes at tick `tick` (order: see
    /// [`Tamper`]). Deterministic: the result depends only on (cfg, ticks, seed, stream), the
    /// tick and the inputs. Never panics, whatever the numbers in the boxes.
    pub fn apply(
        &mut self,
        tick: u64,
        boxes: &[Detection],
        image_width: u32,
        image_height: u32,
    ) -> Outcome {
        if self.is_passthrough() || !in_window(&self.window, tick) {
            return Outcome::untouched(boxes);
        }
        let class = self.target_class;
        let spurious_on = self.spurious_active_at(tick);
        let bias_on = self.bias_active_at(tick);
        let misclass_on = self.misclassification_active_at(tick);

        let extra =
            if spurious_on { self.spurious.as_ref().map_or(0, |s| s.b as usize) } else { 0 };
        let mut out = Vec::with_capacity(boxes.len() + extra);
        out.extend_from_slice(boxes);
        let mut outcome = Outcome { boxes: Vec::new(), ..Outcome::untouched(&[]) };
        outcome.misclassification_active = misclass_on;

        let nominal = out.iter().position(|d| d.class == class);

        // 1. Bias on the nominal box.
        if bias_on && let (Some(i), Some(bias)) = (nominal, self.bias.as_ref()) {
            bias.apply(&mut out[i], &mut outcome);
        }

        // 2. Spurious boxes from the (biased) nominal box.
        if spurious_on && let (Some(i), Some(sp)) = (nominal, self.spurious.as_mut()) {
            let nom = out[i];
            sp.add(tick, nom, class, (image_width, image_height), &mut out, &mut outcome);
        }

        // 3. Misclassification on every target-class box.
        if misclass_on && let Some(m) = self.misclassification.as_ref() {
            m.apply(class, &mut out, &mut outcome);
        }

        // 4. Latency and loss: two uniforms per tick, always.
        if let Some(l) = self.latency.as_mut()
            && in_window(&l.window, tick)
        {
            l.draw(tick, &mut outcome);
        }

        outcome.boxes = out;
        outcome
    }
}
