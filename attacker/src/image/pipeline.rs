//! [`ImageTamper`]: the configured image models applied to one target's camera frames.

use std::path::Path;

use advswarm_protocol::Detection;
use rand_chacha::ChaCha8Rng;

use super::frame::{Change, RgbFrame};
use super::image_model_id as id;
use super::occlusion::{OcclusionReport, occlude};
use super::paste::{PasteReport, paste};
use super::perturbation::Perturbation;
use super::{ImageAttackError, apply_noise};
use crate::config::{AttackConfig, NoiseKind, OcclusionConfig, ScheduleConfig, Window};
use crate::schedule::{AttackSchedule, model_rng, seek_tick};

/// Which image models act at one tick (schedule and windows).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ActiveImageModels {
    /// `noise` is active.
    pub noise: bool,
    /// `occlusion` is active.
    pub occlusion: bool,
    /// `paste` is active.
    pub paste: bool,
    /// `perturbation` is active.
    pub perturbation: bool,
}

impl ActiveImageModels {
    /// Whether any model is active.
    pub fn any(&self) -> bool {
        self.noise || self.occlusion || self.paste || self.perturbation
    }

    /// The active models' names in application order, joined by `+` (`"paste+noise"`); empty
    /// when none is (a compact CSV cell).
    pub fn names(&self) -> String {
        let all = [
            (self.perturbation, "perturbation"),
            (self.paste, "paste"),
            (self.occlusion, "occlusion"),
            (self.noise, "noise"),
        ];
        all.iter().filter(|(on, _)| *on).map(|(_, n)| *n).collect::<Vec<_>>().join("+")
    }
}

/// What the image models did to one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageOutcome {
    /// The models active this tick.
    pub active: ActiveImageModels,
    /// The perturbation's change, when active.
    pub perturbation: Option<Change>,
    /// What `paste` did, when active.
    pub paste: Option<PasteReport>,
    /// What `occlusion` did, when active.
    pub occlusion: Option<OcclusionReport>,
    /// The noise's change, when active.
    pub noise: Option<Change>,
    /// The whole frame's change, input to output (models overlap, so this is not a sum).
    pub total: Change,
}

impl ImageOutcome {
    /// Pasted copies this tick.
    pub fn pasted(&self) -> u32 {
        self.paste.as_ref().map_or(0, |p| u32::try_from(p.pasted.len()).unwrap_or(u32::MAX))
    }

    /// Whether a model that needs the target (occlusion, paste) found none this tick.
    pub fn no_target(&self) -> bool {
        self.paste.as_ref().is_some_and(|p| p.no_target)
            || self.occlusion.as_ref().is_some_and(|o| o.no_target)
    }
}

#[derive(Debug, Clone)]
struct Gate {
    schedule: Option<AttackSchedule>,
    window: Option<Window>,
}

impl Gate {
    fn new(
        schedule: &Option<ScheduleConfig>,
        window: Option<Window>,
        ticks: u64,
        seed: u64,
        stream: u64,
        model: u64,
    ) -> Gate {
        let schedule = schedule
            .as_ref()
            .map(|s| AttackSchedule::draw(s.n, s.p, ticks, &mut model_rng(seed, stream, model)));
        Gate { schedule, window }
    }

    fn open(&self, tick: u64) -> bool {
        self.window.as_ref().is_none_or(|w| w.contains(tick))
            && self.schedule.as_ref().is_none_or(|s| s.is_active(tick))
    }
}

#[derive(Debug, Clone)]
struct Noise {
    eps: f64,
    kind: NoiseKind,
    gate: Gate,
    rng: ChaCha8Rng,
}

#[derive(Debug, Clone)]
struct Occlusion {
    cfg: OcclusionConfig,
    gate: Gate,
    rng: ChaCha8Rng,
}

#[derive(Debug, Clone)]
struct Paste {
    b: u32,
    q: f64,
    gate: Gate,
    rng: ChaCha8Rng,
}

#[derive(Debug, Clone)]
struct Replay {
    delta: Perturbation,
    eps: Option<f64>,
    gate: Gate,
}

/// The image attack on one target's camera: every `[attack.image.*]` model of an
/// [`AttackConfig`], schedules drawn up front, per-tick draws seeded by (seed, stream, model,
/// tick).
///
/// Order within one tick, each model only when its schedule and window (and the global
/// `attack.window`) let it:
/// 1. **perturbation**: δ added (it was computed against clean frames, so it goes first);
/// 2. **paste**: copies of the target's region as the frame now is;
/// 3. **occlusion**: a patch over the true target box (copies overlapping it are covered too);
/// 4. **noise**: over the whole frame, last, so its L∞ bound holds on top of the others' edits.
#[derive(Debug, Clone)]
pub struct ImageTamper {
    target_class: u16,
    window: Option<Window>,
    perturbation: Option<Replay>,
    paste: Option<Paste>,
    occlusion: Option<Occlusion>,
    noise: Option<Noise>,
}

impl ImageTamper {
    /// `ticks` = K of the run; `seed` = run seed; `stream` = the target robot's index (two
    /// targets get independent draws). Validates `cfg` and reads the perturbation file, if
    /// any (a relative path is relative to the working directory). Without `[attack.image]`
    /// the result is a pass-through.
    pub fn new(
        cfg: &AttackConfig,
        ticks: u64,
        seed: u64,
        stream: u64,
    ) -> Result<ImageTamper, ImageAttackError> {
        cfg.validate(ticks)?;
        let gate = |s: &Option<ScheduleConfig>, w: Option<Window>, model| {
            Gate::new(s, w, ticks, seed, stream, model)
        };
        let none = crate::config::ImageConfig::default();
        let img = cfg.image.as_ref().unwrap_or(&none);
        let perturbation = match &img.perturbation {
            None => None,
            Some(p) => Some(Replay {
                delta: Perturbation::load(Path::new(&p.file))?,
                eps: p.eps,
                gate: gate(&p.schedule, p.window, id::PERTURBATION_SCHEDULE),
            }),
        };
        Ok(ImageTamper {
            target_class: cfg.target_class,
            window: cfg.window,
            perturbation,
            paste: img.paste.as_ref().map(|p| Paste {
                b: p.b,
                q: p.q,
                gate: gate(&p.schedule, p.window, id::PASTE_SCHEDULE),
                rng: model_rng(seed, stream, id::PASTE_CORNERS),
            }),
            occlusion: img.occlusion.as_ref().map(|o| Occlusion {
                cfg: o.clone(),
                gate: gate(&o.schedule, o.window, id::OCCLUSION_SCHEDULE),
                rng: model_rng(seed, stream, id::OCCLUSION_DRAWS),
            }),
            noise: img.noise.as_ref().map(|n| Noise {
                eps: n.eps,
                kind: n.kind,
                gate: gate(&n.schedule, n.window, id::NOISE_SCHEDULE),
                rng: model_rng(seed, stream, id::NOISE_DRAWS),
            }),
        })
    }

    /// No image model configured: [`apply`](Self::apply) never touches a frame.
    pub fn is_passthrough(&self) -> bool {
        self.perturbation.is_none()
            && self.paste.is_none()
            && self.occlusion.is_none()
            && self.noise.is_none()
    }

    /// The perturbation replayed, if that model is configured (its size can be checked
    /// against the camera's before the run).
    pub fn perturbation(&self) -> Option<&Perturbation> {
        self.perturbation.as_ref().map(|r| &r.delta)
    }

    /// Which models act at `tick` (schedules and windows), independent of the frames.
    pub fn active_at(&self, tick: u64) -> ActiveImageModels {
        if !self.window.as_ref().is_none_or(|w| w.contains(tick)) {
            return ActiveImageModels::default();
        }
        ActiveImageModels {
            noise: self.noise.as_ref().is_some_and(|m| m.gate.open(tick)),
            occlusion: self.occlusion.as_ref().is_some_and(|m| m.gate.open(tick)),
            paste: self.paste.as_ref().is_some_and(|m| m.gate.open(tick)),
            perturbation: self.perturbation.as_ref().is_some_and(|m| m.gate.open(tick)),
        }
    }

    /// Applies the models active at `tick` to `frame` (order: see [`ImageTamper`]), finding
    /// the target among `oracle_boxes`. Deterministic: the result depends only on (cfg, ticks,
    /// seed, stream), the tick and the inputs. The only error is an active perturbation of
    /// another size than the frame, and the frame is then untouched.
    pub fn apply(
        &mut self,
        tick: u64,
        frame: &mut RgbFrame<'_>,
        oracle_boxes: &[Detection],
    ) -> Result<ImageOutcome, ImageAttackError> {
        let active = self.active_at(tick);
        let mut out = ImageOutcome {
            active,
            perturbation: None,
            paste: None,
            occlusion: None,
            noise: None,
            total: Change::default(),
        };
        if !active.any() {
            return Ok(out);
        }
        if active.perturbation
            && let Some(r) = &self.perturbation
        {
            r.delta.check_size(frame.width(), frame.height())?;
        }
        let before = frame.data().to_vec();
        let class = self.target_class;
        if active.perturbation
            && let Some(r) = &self.perturbation
        {
            out.perturbation = Some(r.delta.apply(frame, r.eps)?);
        }
        if active.paste
            && let Some(p) = self.paste.as_mut()
        {
            seek_tick(&mut p.rng, tick);
            out.paste = Some(paste(frame, oracle_boxes, class, p.b, p.q, &mut p.rng));
        }
        if active.occlusion
            && let Some(o) = self.occlusion.as_mut()
        {
            seek_tick(&mut o.rng, tick);
            out.occlusion = Some(occlude(frame, oracle_boxes, class, &o.cfg, &mut o.rng));
        }
        if active.noise
            && let Some(n) = self.noise.as_mut()
        {
            seek_tick(&mut n.rng, tick);
            out.noise = Some(apply_noise(frame, n.eps, n.kind, &mut n.rng));
        }
        out.total = Change::between(&before, frame.data());
        Ok(out)
    }
}
