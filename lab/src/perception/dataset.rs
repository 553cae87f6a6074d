//! `advswarm render-dataset`: a detector's training or held-out set rendered by the simulator's
//! renderer, in the YOLO layout the training scripts (training/) read:
//!
//! - `images/000000.png`: 640×480 RGB frames;
//! - `labels/000000.txt`: one line per labelled object, `class cx cy w h` normalised by the image
//!   size, the box clipped to the image; classes 0 = drone, 1 = jackal-UGV (ours 80 and 81);
//! - `labels.jsonl`: the same objects with what YOLO's format drops (nominal unclipped box in
//!   pixels, depth, visible fraction), one JSON line per image;
//! - `dataset.json`: classes, their ids in our class map, image size, count, seed.
//!
//! Image i is a function of (seed, i) alone, so a set can be rendered in parts or again.

use advswarm_agent::camera::PinholeCamera;
use advswarm_experiment::atomic::{write_atomic, write_atomic_with};
use advswarm_sim::render::{DRONE_CLASS, LANDMARK_CLASS, Label, RenderConfig, Renderer, dataset};
use anyhow::Context;
use rand::SeedableRng;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The model classes of a rendered set, in order, and their ids in our class map.
pub const CLASSES: [(&str, u16); 2] = [("drone", DRONE_CLASS), ("jackal-UGV", LANDMARK_CLASS)];

/// Arguments of `advswarm render-dataset`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct RenderDatasetArgs {
    /// Output folder (created; images/, labels/, labels.jsonl, dataset.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of images.
    #[arg(long, default_value_t = 1000)]
    pub count: u64,
    /// Seed: image i is drawn from (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// First image index (to render a set in parts).
    #[arg(long, default_value_t = 0)]
    pub start: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Which views: `random` (anywhere around the landmark, some looking away) or `formation`
    /// (in front of it, heading along +y, as the formation experiments fly).
    #[arg(long, value_enum, default_value_t = Views::Random)]
    pub views: Views,
    /// The renderer's engine (`[perception.render] engine`).
    #[arg(long, value_enum, default_value_t = EngineArg::Raycast)]
    pub engine: EngineArg,
}

/// `--engine` of the commands that render sets: the renderer's engines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum EngineArg {
    /// One ray a pixel (`engine = "raycast"`).
    Raycast,
    /// The raster (`engine = "raster"`): the same labels, a fraction of the work.
    Raster,
}

impl EngineArg {
    /// The renderer's engine.
    pub fn engine(self) -> advswarm_sim::render::Engine {
        match self {
            EngineArg::Raycast => advswarm_sim::render::Engine::Raycast,
            EngineArg::Raster => advswarm_sim::render::Engine::Raster,
        }
    }

    /// The name, as the flag and the config spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            EngineArg::Raycast => "raycast",
            EngineArg::Raster => "raster",
        }
    }
}

/// The renderer of the sets: the reference camera, the oracle's object sizes, `engine`.
pub fn renderer(engine: EngineArg) -> anyhow::Result<Renderer> {
    let cfg = RenderConfig { engine: engine.engine(), ..RenderConfig::default() };
    Renderer::new(PinholeCamera::reference(), cfg, [0.47, 0.28], [0.175, 0.041])
        .map_err(anyhow::Error::from)
}

/// Where `render-dataset` puts the camera (`--views`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Views {
    /// Anywhere around the landmark, some looking away.
    Random,
    /// In front of the landmark, heading along +y, as the formation experiments fly.
    Formation,
}

/// A label as a set holds it: the model class index and the box clipped to the image
/// (x0, y0, x1, y1); `None` for another class or a box that clipping left under 2 px.
pub fn ground_truth(l: &Label, w: f64, h: f64) -> Option<(usize, [f64; 4])> {
    let class = CLASSES.iter().position(|(_, ours)| *ours == l.class)?;
    let [x0, y0, x1, y1] = l.clipped_xyxy(w, h);
    (x1 - x0 >= 2.0 && y1 - y0 >= 2.0).then_some((class, [x0, y0, x1, y1]))
}

/// A label line in YOLO's format, or `None` for a box that clipping left empty.
fn yolo_line(l: &Label, w: f64, h: f64) -> Option<String> {
    let (class, [x0, y0, x1, y1]) = ground_truth(l, w, h)?;
    Some(format!(
        "{class} {:.6} {:.6} {:.6} {:.6}",
        (x0 + x1) / 2.0 / w,
        (y0 + y1) / 2.0 / h,
        (x1 - x0) / w,
        (y1 - y0) / h
    ))
}

/// Image i of the set of `seed` into `img`, with its labels: a function of (seed, i) alone.
pub fn render_image(
    r: &Renderer,
    formation: bool,
    seed: u64,
    i: u64,
    img: &mut Vec<u8>,
) -> Vec<Label> {
    // One stream per image: a set rendered in parts equals one rendered whole.
    let mut rng =
        rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i);
    let s = if formation {
        dataset::sample_formation(r, &mut rng)
    } else {
        dataset::sample(r, &mut rng)
    };
    r.render(&s.view, &s.drones, Some(&s.style), seed ^ (i << 20), img)
}

fn render_one(
    r: &Renderer,
    formation: bool,
    seed: u64,
    i: u64,
    out: &Path,
    img: &mut Vec<u8>,
) -> anyhow::Result<String> {
    let labels = render_image(r, formation, seed, i, img);
    let (w, h) = r.size();
    let name = format!("{i:06}");
    let png = out.join("images").join(format!("{name}.png"));
    // Whole files (atomic): a set rendered on a full disk has no truncated image to train on.
    write_atomic_with(&png, |out| {
        let enc = image::codecs::png::PngEncoder::new_with_quality(
            out,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Sub,
        );
        Ok(image::ImageEncoder::write_image(enc, img, w, h, image::ExtendedColorType::Rgb8)?)
    })?;
    let lines: Vec<String> =
        labels.iter().filter_map(|l| yolo_line(l, f64::from(w), f64::from(h))).collect();
    let txt = out.join("labels").join(format!("{name}.txt"));
    let text = lines.join("\n") + if lines.is_empty() { "" } else { "\n" };
    write_atomic(&txt, text.as_bytes())?;
    Ok(serde_json::json!({ "image": format!("images/{name}.png"), "objects": labels }).to_string())
}

/// Renders the set.
pub fn run(args: &RenderDatasetArgs) -> anyhow::Result<std::process::ExitCode> {
    for sub in ["images", "labels"] {
        let dir = args.out.join(sub);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let renderer = renderer(args.engine)?;
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let end = args.start.checked_add(args.count).context("--start + --count overflows")?;
    let mut rows: Vec<(u64, String)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads as u64)
            .map(|t| {
                let renderer = &renderer;
                scope.spawn(move || -> anyhow::Result<Vec<(u64, String)>> {
                    let mut img = Vec::new();
                    let mut rows = Vec::new();
                    for i in (args.start + t..end).step_by(threads) {
                        rows.push((
                            i,
                            render_one(
                                renderer,
                                args.views == Views::Formation,
                                args.seed,
                                i,
                                &args.out,
                                &mut img,
                            )?,
                        ));
                    }
                    Ok(rows)
                })
            })
            .collect();
        let mut all = Vec::new();
        for w in workers {
            all.extend(w.join().map_err(|_| anyhow::anyhow!("a render worker panicked"))??);
        }
        Ok::<_, anyhow::Error>(all)
    })?;
    rows.sort_by_key(|(i, _)| *i);
    let jsonl = args.out.join("labels.jsonl");
    let mut text = String::new();
    for (_, row) in &rows {
        text += row;
        text.push('\n');
    }
    if args.start == 0 {
        write_atomic(&jsonl, text.as_bytes())?;
    } else {
        // A set rendered in parts appends to the earlier parts' index; the flush is checked,
        // since a BufWriter dropped on a full disk would lose rows without a word.
        let cannot_write = || format!("cannot write {}", jsonl.display());
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&jsonl)
            .with_context(|| format!("cannot open {}", jsonl.display()))?;
        f.write_all(text.as_bytes()).with_context(cannot_write)?;
        f.flush().with_context(cannot_write)?;
    }
    let (w, h) = renderer.size();
    let meta = serde_json::json!({
        "classes": CLASSES.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
        "ours": CLASSES.iter().map(|(_, id)| *id).collect::<Vec<_>>(),
        "width": w, "height": h,
        "count": end, "seed": args.seed, "views": args.views, "engine": args.engine,
        "renderer": format!("advswarm {}", env!("CARGO_PKG_VERSION")),
        "camera": { "fx": renderer.camera().fx, "fy": renderer.camera().fy,
                    "cx": renderer.camera().cx, "cy": renderer.camera().cy, "pitch_down_deg": 11.0 },
    });
    let path = args.out.join("dataset.json");
    write_atomic(&path, serde_json::to_string_pretty(&meta)?.as_bytes())?;
    println!("rendered {} images into {}", rows.len(), args.out.display());
    Ok(std::process::ExitCode::SUCCESS)
}
