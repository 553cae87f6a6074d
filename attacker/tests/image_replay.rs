//! Perturbation replay from a PNG (exact δ, eps clamp, clear errors naming the file) and the
//! camera image codec (raw RGB8 and JPEG).

use std::path::{Path, PathBuf};

use advswarm_attacker::image::{Change, Perturbation, RgbFrame, decode_rgb, encode_rgb};
use advswarm_attacker::{AttackConfig, ImageAttackError, ImageTamper};
use advswarm_protocol::{Image, ImageEncoding};
use image::{ImageBuffer, Luma, Rgb, Rgba};

const PW: u32 = 4;
const PH: u32 = 3;

/// δ for the hand-made 4 x 3 perturbation: the extremes −128 and 127, zero, and small values.
fn delta() -> Vec<i16> {
    let mut d = vec![0i16; (PW * PH * 3) as usize];
    let set = [(0, -128), (1, 127), (2, 0), (3, 5), (4, -5), (5, 8), (6, -9), (7, 1), (35, 100)];
    for (i, v) in set {
        d[i] = v;
    }
    d
}

fn write_rgb_png(dir: &Path, name: &str, w: u32, h: u32, d: &[i16]) -> PathBuf {
    let raw: Vec<u8> = d.iter().map(|v| (v + 128) as u8).collect();
    let img: ImageBuffer<Rgb<u8>, _> = ImageBuffer::from_raw(w, h, raw).unwrap();
    let path = dir.join(name);
    img.save(&path).unwrap();
    path
}

fn frame_bytes() -> Vec<u8> {
    (0..PW * PH * 3).map(|i| (i * 7 % 256) as u8).collect()
}

fn expected(before: &[u8], d: &[i16], e: i16) -> Vec<u8> {
    before
        .iter()
        .zip(d)
        .map(|(&v, &d)| (i16::from(v) + d.clamp(-e, e)).clamp(0, 255) as u8)
        .collect()
}

#[test]
fn replay_adds_exactly_delta() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_rgb_png(dir.path(), "pgd.png", PW, PH, &delta());
    let p = Perturbation::load(&path).unwrap();
    assert_eq!((p.width(), p.height(), p.path()), (PW, PH, path.as_path()));
    assert_eq!(p.delta(), delta().as_slice());
    let before = frame_bytes();
    let mut data = before.clone();
    let c = p.apply(&mut RgbFrame::new(&mut data, PW, PH).unwrap(), None).unwrap();
    assert_eq!(data, expected(&before, &delta(), 255));
    // Channel 0 was 0: −128 clamps to 0 (no change); channel 1 was 7: +127 gives 134.
    assert_eq!((data[0], data[1], data[3]), (0, 134, 26));
    assert_eq!(c, Change::between(&before, &data));
    assert_eq!(c.linf, 127);

    let mut data = before.clone();
    let c = p.apply(&mut RgbFrame::new(&mut data, PW, PH).unwrap(), Some(8.5)).unwrap();
    assert_eq!(data, expected(&before, &delta(), 8));
    assert_eq!(c.linf, 8);
}

#[test]
fn rgba_and_grey_pngs_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let d = delta();
    let rgba: Vec<u8> = d
        .chunks(3)
        .flat_map(|p| [(p[0] + 128) as u8, (p[1] + 128) as u8, (p[2] + 128) as u8, 7])
        .collect();
    let path = dir.path().join("rgba.png");
    ImageBuffer::<Rgba<u8>, _>::from_raw(PW, PH, rgba).unwrap().save(&path).unwrap();
    assert_eq!(Perturbation::load(&path).unwrap().delta(), d.as_slice());

    let grey: Vec<u8> = (0..PW * PH).map(|i| (i * 20) as u8).collect();
    let path = dir.path().join("grey.png");
    ImageBuffer::<Luma<u8>, _>::from_raw(PW, PH, grey.clone()).unwrap().save(&path).unwrap();
    let want: Vec<i16> = grey.iter().flat_map(|&g| [i16::from(g) - 128; 3]).collect();
    assert_eq!(Perturbation::load(&path).unwrap().delta(), want.as_slice());
}

fn file_reason(r: Result<Perturbation, ImageAttackError>, path: &Path) -> String {
    match r {
        Err(e @ ImageAttackError::PerturbationFile { .. }) => {
            let text = e.to_string();
            assert!(text.starts_with("attack.image.perturbation.file"), "{text}");
            assert!(text.contains(&path.display().to_string()), "{text}");
            text
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn missing_unreadable_and_wrong_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such.png");
    assert!(file_reason(Perturbation::load(&missing), &missing).contains("cannot open"));

    let garbage = dir.path().join("garbage.png");
    std::fs::write(&garbage, b"this is not a PNG").unwrap();
    file_reason(Perturbation::load(&garbage), &garbage);

    let truncated = dir.path().join("truncated.png");
    let good = write_rgb_png(dir.path(), "good.png", PW, PH, &delta());
    let bytes = std::fs::read(good).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    file_reason(Perturbation::load(&truncated), &truncated);

    let sixteen = dir.path().join("sixteen.png");
    ImageBuffer::<Rgb<u16>, _>::from_raw(PW, PH, vec![0u16; (PW * PH * 3) as usize])
        .unwrap()
        .save(&sixteen)
        .unwrap();
    assert!(file_reason(Perturbation::load(&sixteen), &sixteen).contains("8 bits"));

    // A JPEG under a .png name is not guessed into: the format is PNG or an error.
    let jpeg = dir.path().join("jpeg.png");
    let img = encode_rgb(&frame_bytes(), PW, PH, ImageEncoding::Jpeg).unwrap();
    std::fs::write(&jpeg, img.data).unwrap();
    file_reason(Perturbation::load(&jpeg), &jpeg);
}

#[test]
fn wrong_size_is_an_error_naming_the_file_and_leaves_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_rgb_png(dir.path(), "pgd.png", PW, PH, &delta());
    let p = Perturbation::load(&path).unwrap();
    let before = vec![9u8; 5 * 3 * 3];
    let mut data = before.clone();
    let e = p.apply(&mut RgbFrame::new(&mut data, 5, 3).unwrap(), None).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, ImageAttackError::PerturbationSize { got_width: 4, width: 5, .. }));
    assert!(
        text.contains(&path.display().to_string()) && text.contains("4x3") && text.contains("5x3"),
        "{text}"
    );
    assert_eq!(data, before);
}

/// The config of a replay of `file`, valid TOML whatever the file holds.
fn replay_of(file: &Path) -> AttackConfig {
    let text = format!("[image.perturbation]\nfile = {:?}\n", file.display().to_string());
    toml::from_str(&text).expect("a valid [image] table")
}

fn tamper_with(file: &Path) -> Result<ImageTamper, ImageAttackError> {
    ImageTamper::new(&replay_of(file), 100, 1, 0)
}

#[test]
fn the_tamper_reads_the_file_when_built() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("models/pgd-landmark.png");
    let e = tamper_with(&missing).unwrap_err();
    assert!(e.to_string().contains("models/pgd-landmark.png"), "{e}");

    let path = write_rgb_png(dir.path(), "pgd.png", PW, PH, &delta());
    let mut t = tamper_with(&path).unwrap();
    assert_eq!(t.perturbation().map(|p| p.width()), Some(PW));
    let before = frame_bytes();
    let mut data = before.clone();
    let out = t.apply(3, &mut RgbFrame::new(&mut data, PW, PH).unwrap(), &[]).unwrap();
    assert!(out.active.perturbation);
    assert_eq!(data, expected(&before, &delta(), 255));
    assert_eq!(out.total, Change::between(&before, &data));
    // Wrong size through the tamper too: an error, the frame untouched.
    let mut data = vec![1u8; 8 * 8 * 3];
    assert!(matches!(
        t.apply(4, &mut RgbFrame::new(&mut data, 8, 8).unwrap(), &[]),
        Err(ImageAttackError::PerturbationSize { .. })
    ));
    assert!(data.iter().all(|&v| v == 1));
}

#[test]
fn rgb8_round_trips_and_checks_its_length() {
    let img = Image { encoding: ImageEncoding::Rgb8, data: frame_bytes().into() };
    assert_eq!(decode_rgb(&img, PW, PH).unwrap(), frame_bytes());
    assert_eq!(encode_rgb(&frame_bytes(), PW, PH, ImageEncoding::Rgb8).unwrap(), img);
    assert!(matches!(decode_rgb(&img, PW, PH + 1), Err(ImageAttackError::Decode { .. })));
    assert!(decode_rgb(&img, u32::MAX, u32::MAX).is_err());
    assert!(encode_rgb(&frame_bytes(), PW + 1, PH, ImageEncoding::Rgb8).is_err());
}

#[test]
fn jpeg_round_trips_deterministically_and_bad_jpegs_are_errors() {
    let (w, h) = (32u32, 24u32);
    let rgb: Vec<u8> =
        (0..w * h).flat_map(|i| [(i % 32 * 8) as u8, (i / 32 * 10) as u8, 100]).collect();
    let a = encode_rgb(&rgb, w, h, ImageEncoding::Jpeg).unwrap();
    let b = encode_rgb(&rgb, w, h, ImageEncoding::Jpeg).unwrap();
    assert_eq!(a, b, "same pixels, same bytes");
    assert_eq!(a.encoding, ImageEncoding::Jpeg);
    let back = decode_rgb(&a, w, h).unwrap();
    assert_eq!(back.len(), rgb.len());
    let mean_err = back.iter().zip(&rgb).map(|(x, y)| f64::from(x.abs_diff(*y))).sum::<f64>()
        / rgb.len() as f64;
    assert!(mean_err < 4.0, "quality 90: {mean_err}");
    assert!(matches!(decode_rgb(&a, w, h + 1), Err(ImageAttackError::Decode { .. })));
    let junk = Image { encoding: ImageEncoding::Jpeg, data: b"not a jpeg".to_vec().into() };
    assert!(matches!(decode_rgb(&junk, w, h), Err(ImageAttackError::Decode { .. })));
    let cut = Image { encoding: ImageEncoding::Jpeg, data: a.data.slice(..20) };
    assert!(decode_rgb(&cut, w, h).is_err());
}
