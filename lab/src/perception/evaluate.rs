//! `advswarm evaluate-detector`: the shipped detector on a held-out set rendered in memory by
//! each engine, scored as training/evaluate.py scores it — per class AP@0.5 (COCO's 101-point
//! interpolation, detections matched greedily by confidence at IoU ≥ 0.5, NMS at confidence
//! 0.001 so the whole precision–recall curve counts), and the jackal's median relative width
//! error over the matches of confidence ≥ 0.25 — but through the agent's own [`Detector`]
//! (letterbox, ONNX Runtime, decode, NMS), with no Python and no files.
//!
//! Image i of `--seed` is `render-dataset`'s image i of that seed, so a set scored here is the
//! set `render-dataset --seed S --engine E` writes.

use super::dataset::{CLASSES, EngineArg, Views, ground_truth, render_image, renderer};
use advswarm_agent::perception::Detector;
use advswarm_experiment::perception::PerceptionSection;
use anyhow::Context;
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `advswarm evaluate-detector`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct EvaluateDetectorArgs {
    /// Images per engine.
    #[arg(long, default_value_t = 600)]
    pub count: u64,
    /// The set's seed (2: the held-out set of training/README.md; another: a fresh one).
    #[arg(long, default_value_t = 2)]
    pub seed: u64,
    /// Which views (`render-dataset --views`).
    #[arg(long, value_enum, default_value_t = Views::Random)]
    pub views: Views,
    /// Engines to render the set with, comma-separated; each is scored on the same views.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "raycast,raster")]
    pub engine: Vec<EngineArg>,
    /// The ONNX model (default: `[perception.detector] model`, the shipped one).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Also write the scores as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// The scores of one engine's set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scores {
    /// The engine.
    pub engine: EngineArg,
    /// Images.
    pub images: u64,
    /// Ground-truth boxes per class (drone, jackal-UGV).
    pub gt_per_class: [usize; 2],
    /// AP@0.5 per class (`None` without ground truth of the class).
    pub ap50: [Option<f64>; 2],
    /// The jackal's median |w_det − w_gt| / w_gt over matches of confidence ≥ 0.25.
    pub jackal_median_rel_width_error: Option<f64>,
    /// The share of jackal boxes matched at confidence ≥ 0.25.
    pub jackal_recall_at_width_conf: f64,
    /// Seconds rendering, seconds detecting.
    pub render_s: f64,
    /// See `render_s`.
    pub detect_s: f64,
}

/// Confidence from which a match counts toward the width error (evaluate.py's `width_conf`).
const WIDTH_CONF: f64 = 0.25;

/// COCO-style AP: precision made monotone, sampled at recall 0, 0.01, …, 1; each item is
/// (confidence, true positive).
pub fn ap101(mut dets: Vec<(f64, bool)>, n_gt: usize) -> Option<f64> {
    if n_gt == 0 {
        return None;
    }
    if dets.is_empty() {
        return Some(0.0);
    }
    // Stable, by descending confidence.
    dets.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut tp, mut fp) = (0.0, 0.0);
    let mut rec = vec![0.0];
    let mut prec = vec![1.0];
    for (_, hit) in &dets {
        if *hit {
            tp += 1.0
        } else {
            fp += 1.0
        }
        rec.push(tp / n_gt as f64);
        prec.push(tp / f64::max(tp + fp, 1e-12));
    }
    rec.push(1.0);
    prec.push(0.0);
    for i in (0..prec.len() - 1).rev() {
        prec[i] = prec[i].max(prec[i + 1]);
    }
    let sum: f64 = (0..=100)
        .map(|k| {
            let x = f64::from(k) / 100.0;
            // Precision at the first recall ≥ x.
            rec.iter().position(|r| *r >= x).map_or(0.0, |i| prec[i])
        })
        .sum();
    Some(sum / 101.0)
}

/// IoU of two (x0, y0, x1, y1) boxes.
pub(crate) fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Greedy matching by descending confidence: for each detection (conf, xyxy), the index of the
/// unused ground-truth box of highest IoU ≥ 0.5, if any.
pub fn greedy_match(dets: &[(f64, [f64; 4])], gts: &[[f64; 4]]) -> Vec<Option<usize>> {
    let mut order: Vec<usize> = (0..dets.len()).collect();
    order.sort_by(|a, b| dets[*b].0.total_cmp(&dets[*a].0));
    let mut used = vec![false; gts.len()];
    let mut out = vec![None; dets.len()];
    for d in order {
        let best = (0..gts.len())
            .filter(|g| !used[*g])
            .map(|g| (g, iou(&dets[d].1, &gts[g])))
            .filter(|(_, v)| *v >= 0.5)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((g, _)) = best {
            used[g] = true;
            out[d] = Some(g);
        }
    }
    out
}

/// A (centre x, centre y, w, h) box as (x0, y0, x1, y1).
pub(crate) fn xyxy(xywh: &[f64; 4]) -> [f64; 4] {
    let [x, y, w, h] = *xywh;
    [x - w / 2.0, y - h / 2.0, x + w / 2.0, y + h / 2.0]
}

/// Scores one engine's rendering of the set.
fn score(
    args: &EvaluateDetectorArgs,
    engine: EngineArg,
    det: &mut Detector,
) -> anyhow::Result<Scores> {
    let r = renderer(engine)?;
    let (w, h) = r.size();
    let formation = args.views == Views::Formation;
    let mut per_class: [Vec<(f64, bool)>; 2] = [Vec::new(), Vec::new()];
    let mut n_gt = [0usize; 2];
    let (mut widths, mut jackal_found) = (Vec::new(), 0usize);
    let (mut render_s, mut detect_s) = (0.0, 0.0);
    let mut img = Vec::new();
    for i in 0..args.count {
        let t = Instant::now();
        let labels = render_image(&r, formation, args.seed, i, &mut img);
        render_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let out = det.detect(&img, w, h).with_context(|| format!("image {i}"))?;
        detect_s += t.elapsed().as_secs_f64();
        let gts: Vec<(usize, [f64; 4])> =
            labels.iter().filter_map(|l| ground_truth(l, f64::from(w), f64::from(h))).collect();
        for (c, (_, ours)) in CLASSES.iter().enumerate() {
            let g: Vec<[f64; 4]> = gts.iter().filter(|(k, _)| *k == c).map(|(_, b)| *b).collect();
            n_gt[c] += g.len();
            let d: Vec<(f64, [f64; 4])> = out
                .detections
                .iter()
                .filter(|d| d.class == *ours)
                .map(|d| (d.conf, xyxy(&d.xywh)))
                .collect();
            let m = greedy_match(&d, &g);
            per_class[c].extend(d.iter().zip(&m).map(|((conf, _), hit)| (*conf, hit.is_some())));
            if c == 1 {
                let confident: Vec<(f64, [f64; 4])> =
                    d.iter().copied().filter(|(conf, _)| *conf >= WIDTH_CONF).collect();
                for (dd, gi) in confident.iter().zip(greedy_match(&confident, &g)) {
                    if let Some(gi) = gi {
                        let wt = g[gi][2] - g[gi][0];
                        widths.push(((dd.1[2] - dd.1[0]) - wt).abs() / wt);
                        jackal_found += 1;
                    }
                }
            }
        }
    }
    widths.sort_by(f64::total_cmp);
    let median = (!widths.is_empty()).then(|| {
        let n = widths.len();
        if n % 2 == 1 { widths[n / 2] } else { (widths[n / 2 - 1] + widths[n / 2]) / 2.0 }
    });
    let [drone, jackal] = per_class;
    Ok(Scores {
        engine,
        images: args.count,
        gt_per_class: n_gt,
        ap50: [ap101(drone, n_gt[0]), ap101(jackal, n_gt[1])],
        jackal_median_rel_width_error: median,
        jackal_recall_at_width_conf: jackal_found as f64 / n_gt[1].max(1) as f64,
        render_s,
        detect_s,
    })
}

/// Runs `advswarm evaluate-detector`.
pub fn run(args: &EvaluateDetectorArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!((1..=100_000).contains(&args.count), "--count must be from 1 to 100 000");
    let mut cfg = PerceptionSection::default().detector;
    if let Some(m) = &args.model {
        cfg.model = m.clone();
    }
    // The whole precision–recall curve: keep nearly every box, as evaluate.py does.
    cfg.nms.conf_threshold = 0.001;
    cfg.threads = 1;
    let mut det = Detector::load(&cfg).context("perception.detector")?;
    let mut all = Vec::new();
    for engine in &args.engine {
        let s = score(args, *engine, &mut det)?;
        let f = |v: Option<f64>| v.map_or("—".into(), |v| format!("{v:.3}"));
        println!(
            "{:8} {} images (seed {}): AP@0.5 jackal {} drone {}; jackal width error median {} \
             (recall {:.3} at conf ≥ {WIDTH_CONF}); render {:.1} ms, detect {:.1} ms an image",
            engine.as_str(),
            s.images,
            args.seed,
            f(s.ap50[1]),
            f(s.ap50[0]),
            s.jackal_median_rel_width_error.map_or("—".into(), |v| format!("{:.2} %", v * 100.0)),
            s.jackal_recall_at_width_conf,
            s.render_s * 1e3 / s.images as f64,
            s.detect_s * 1e3 / s.images as f64,
        );
        all.push(s);
    }
    if let Some(path) = &args.json {
        let doc = serde_json::json!({ "seed": args.seed, "views": args.views, "scores": all });
        advswarm_experiment::atomic::write_atomic(
            path,
            serde_json::to_string_pretty(&doc)?.as_bytes(),
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ap_of_hand_made_rankings() {
        // Every detection right, all found: AP 1.
        assert_eq!(ap101(vec![(0.9, true), (0.8, true)], 2), Some(1.0));
        // Half the boxes found, none wrong: precision 1 up to recall 0.5 (51 of 101 points).
        assert!((ap101(vec![(0.9, true)], 2).unwrap() - 51.0 / 101.0).abs() < 1e-12);
        // A false positive ranked first: precision 1/2 at recall 1, 1 only at recall 0 (the
        // envelope's first point, as pycocotools samples it).
        let ap = ap101(vec![(0.9, false), (0.8, true)], 1).unwrap();
        assert!((ap - (1.0 + 100.0 * 0.5) / 101.0).abs() < 1e-12, "{ap}");
        assert_eq!(ap101(vec![], 0), None);
        assert_eq!(ap101(vec![], 3), Some(0.0));
    }

    fn args(count: u64, model: Option<&str>) -> EvaluateDetectorArgs {
        EvaluateDetectorArgs {
            count,
            seed: 2,
            views: Views::Random,
            engine: vec![EngineArg::Raster],
            model: model.map(PathBuf::from),
            json: None,
        }
    }

    #[test]
    fn bad_arguments_are_clear_errors() {
        let e = format!("{:#}", run(&args(0, None)).unwrap_err());
        assert!(e.contains("--count must be from 1"), "{e}");
        let e = format!("{:#}", run(&args(100_001, None)).unwrap_err());
        assert!(e.contains("--count must be from 1"), "{e}");
        let e = format!("{:#}", run(&args(1, Some("/nonexistent/model.onnx"))).unwrap_err());
        assert!(e.contains("perception.detector") && e.contains("/nonexistent/model.onnx"), "{e}");
    }

    #[test]
    fn matching_is_greedy_by_confidence_and_needs_iou_one_half() {
        let gt = [[0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 30.0, 10.0]];
        // Two detections on the first box: the more confident one takes it.
        let dets = [(0.5, [0.0, 0.0, 10.0, 10.0]), (0.9, [1.0, 0.0, 11.0, 10.0])];
        assert_eq!(greedy_match(&dets, &gt), vec![None, Some(0)]);
        // IoU 1/3 (a 10×10 box shifted by 5): no match.
        assert_eq!(greedy_match(&[(0.9, [25.0, 0.0, 35.0, 10.0])], &gt), vec![None]);
    }
}
