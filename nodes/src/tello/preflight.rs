//! A drone's preflight, on the ground before any takeoff (docs/hardware.md, "Preflight"): it
//! answers as a Tello EDU (`sdk?`), its battery is above `tello.preflight.battery_takeoff_pct`, its state
//! datagrams flow, and with `video = true` its H.264 stream decodes and the detector finds the
//! landmark in most of the first frames. Each check says what it found and, when it failed,
//! what to do; the coordinator lets the team take off only when every drone passed them all.

use super::TelloSection;
use super::link::TelloLink;
use advswarm_protocol::PreflightCheck;
use advswarm_tello::Query;
use advswarm_tello::video::Frame;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// State samples the state check waits for (a Tello sends about ten a second).
const STATE_SAMPLES: u64 = 5;

fn passed(name: &str, detail: String) -> PreflightCheck {
    PreflightCheck { name: name.into(), passed: true, detail, remedy: String::new() }
}

fn failed(name: &str, detail: String, remedy: String) -> PreflightCheck {
    PreflightCheck { name: name.into(), passed: false, detail, remedy }
}

/// The failed `link` check of a drone that could not be reached at all.
pub fn unreachable(drone: &str, error: &anyhow::Error) -> PreflightCheck {
    failed(
        "link",
        format!("{drone}: {error:#}"),
        "Is the drone on (its light blinking), and this host on its Wi-Fi (direct mode: one \
         adapter per drone, robots[i].interface) or on the same access point (station mode: \
         robots[i].tello is the address the router gave it)? Nothing else (the Tello app, \
         another agent) may be talking to it."
            .into(),
    )
}

/// Every check of one drone, in order. `landmark` tells whether the detector finds the
/// landmark in a frame (`None`: no detector, no landmark check).
pub async fn check(
    link: &TelloLink,
    cfg: &TelloSection,
    landmark: Option<&mut dyn FnMut(&Frame) -> bool>,
) -> Vec<PreflightCheck> {
    let mut out = vec![passed("link", format!("{} answers `command`", link.tello().drone()))];
    out.push(sdk(link).await);
    out.push(battery(link, cfg).await);
    let wait = Duration::try_from_secs_f64(cfg.preflight.timeout_s).unwrap_or(Duration::ZERO);
    out.push(state(link, cfg, wait).await);
    if cfg.video.enabled {
        let (video, frames) = video(link, cfg, wait).await;
        out.push(video);
        if let Some(sees) = landmark {
            out.push(landmark_check(&frames, cfg, sees));
        }
    }
    out
}

async fn sdk(link: &TelloLink) -> PreflightCheck {
    let remedy = "advswarm flies Tello EDUs (SDK 2.0 or 3.0): a plain Tello has no station mode \
                  and no `port` command. Update the firmware with the Tello EDU app if it is \
                  an EDU.";
    match link.tello().query(Query::Sdk).await {
        Ok(reply) => match reply.trim().parse::<u32>() {
            Ok(v) if v >= 20 => passed("sdk", format!("SDK {}.{}", v / 10, v % 10)),
            Ok(v) => failed("sdk", format!("SDK {}.{}", v / 10, v % 10), remedy.into()),
            Err(_) => failed("sdk", format!("`sdk?` answered {:?}", reply.trim()), remedy.into()),
        },
        Err(e) => failed("sdk", format!("`sdk?`: {e:#}"), remedy.into()),
    }
}

async fn battery(link: &TelloLink, cfg: &TelloSection) -> PreflightCheck {
    let need = cfg.preflight.battery_takeoff_pct;
    let remedy = format!(
        "Charge or swap the battery: takeoff needs more than {need} % ([tello] \
         battery_takeoff_pct); the drone lands by itself at {} %.",
        cfg.safety.battery_land_pct
    );
    match link.tello().query(Query::Battery).await {
        Ok(reply) => match reply.trim().parse::<f64>() {
            Ok(pct) if pct > need => {
                passed("battery", format!("{pct} % (takeoff needs > {need} %)"))
            }
            Ok(pct) => failed("battery", format!("{pct} % (takeoff needs > {need} %)"), remedy),
            Err(_) => failed("battery", format!("`battery?` answered {:?}", reply.trim()), remedy),
        },
        Err(e) => failed("battery", format!("`battery?`: {e:#}"), remedy),
    }
}

async fn state(link: &TelloLink, cfg: &TelloSection, wait: Duration) -> PreflightCheck {
    let remedy = format!(
        "No state datagrams reached UDP port {} of this host: a firewall, another program on \
         the port, or (station mode) a router that does not pass the drone's datagrams to this \
         host.",
        link.state_port()
    );
    let mut rx = link.state();
    let started = Instant::now();
    let first = rx.borrow().as_ref().map(|s| s.seq);
    let mut seen = 0u64;
    // The rate between the first sample heard and the last (the first may have been waiting).
    let mut first_at = None;
    while seen < STATE_SAMPLES {
        let left = wait.saturating_sub(started.elapsed());
        match tokio::time::timeout(left, rx.changed()).await {
            Ok(Ok(())) => {
                seen += 1;
                first_at.get_or_insert_with(Instant::now);
            }
            _ => break,
        }
    }
    let s = rx.borrow().clone();
    match s {
        Some(s) if seen >= STATE_SAMPLES => {
            let span = first_at.map_or(0.0, |t| t.elapsed().as_secs_f64());
            let hz = (seen - 1) as f64 / span.max(1e-3);
            let temp = s.si.temperature_c[1];
            if temp >= cfg.safety.temperature_warn_c {
                return failed(
                    "state",
                    format!(
                        "{hz:.1} Hz, but {temp} °C (warning at {} °C)",
                        cfg.safety.temperature_warn_c
                    ),
                    "Let the drone cool down, motors off, before the flight.".into(),
                );
            }
            passed("state", format!("{hz:.1} Hz, {temp} °C, height {:.2} m", s.si.height()))
        }
        _ => failed(
            "state",
            format!(
                "{seen} state datagram(s) in {:.1} s{}",
                started.elapsed().as_secs_f64(),
                if first.is_some() { " (it had sent some before)" } else { "" }
            ),
            remedy,
        ),
    }
}

/// The video check, and the frames it saw (for the landmark check).
async fn video(
    link: &TelloLink,
    cfg: &TelloSection,
    wait: Duration,
) -> (PreflightCheck, Vec<Arc<Frame>>) {
    let remedy = format!(
        "No H.264 picture decoded from UDP port {} of this host: a firewall on the port, \
         another program taking the stream (the Tello app), or a drone that does not stream \
         in station mode (docs/hardware.md, \"Video\"). `advswarm tello --drone ADDR streamon` \
         and a video player on udp://0.0.0.0:PORT tell which.",
        link.video_port()
    );
    let Some(mut rx) = link.video_frames() else {
        return (failed("video", "the video receiver is not running".into(), remedy), Vec::new());
    };
    let want = cfg.preflight.frames as usize;
    let started = Instant::now();
    rx.borrow_and_update(); // a frame from before the check is not counted
    let mut frames: Vec<Arc<Frame>> = Vec::with_capacity(want);
    let mut first_at = None;
    while frames.len() < want {
        let left = wait.saturating_sub(started.elapsed());
        match tokio::time::timeout(left, rx.changed()).await {
            Ok(Ok(())) => {
                if let Some(f) = rx.borrow_and_update().clone() {
                    first_at.get_or_insert_with(Instant::now);
                    frames.push(f);
                }
            }
            _ => break,
        }
    }
    let took = started.elapsed().as_secs_f64();
    let check = match frames.last() {
        Some(f) if frames.len() >= want => {
            let span = first_at.map_or(0.0, |t| t.elapsed().as_secs_f64());
            let fps = (frames.len() - 1) as f64 / span.max(1e-3);
            passed(
                "video",
                format!(
                    "{}×{}, {} frames in {took:.1} s ({fps:.0} fps)",
                    f.width,
                    f.height,
                    frames.len()
                ),
            )
        }
        _ => failed("video", format!("{} frame(s) decoded in {took:.1} s", frames.len()), remedy),
    };
    (check, frames)
}

fn landmark_check(
    frames: &[Arc<Frame>],
    cfg: &TelloSection,
    sees: &mut dyn FnMut(&Frame) -> bool,
) -> PreflightCheck {
    let remedy = "Put the drone at its start (robots[i].position and yaw) with the landmark in \
                  front of its camera and nothing between; check the light; a landmark of your \
                  own needs the model fine-tuned on it (training/README.md, \"Your own \
                  landmark\")."
        .to_owned();
    if frames.is_empty() {
        return failed(
            "landmark",
            "not looked for: no video".into(),
            "Mend the video first (above).".into(),
        );
    }
    let found = frames.iter().filter(|f| sees(f)).count();
    let detail = format!(
        "found in {found} of {} frames (needs more than {:.0} %)",
        frames.len(),
        cfg.preflight.landmark_fraction * 100.0
    );
    if found as f64 > cfg.preflight.landmark_fraction * frames.len() as f64 {
        passed("landmark", detail)
    } else {
        failed("landmark", detail, remedy)
    }
}
