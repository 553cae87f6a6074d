use super::*;

const PAD: f32 = 114.0 / 255.0;

/// Value of channel `c` at network pixel (x, y) of a CHW buffer.
fn at(out: &[f32], lb: &Letterbox, c: usize, x: usize, y: usize) -> f32 {
    let (w, h) = lb.input_size();
    out[c * (w * h) as usize + y * w as usize + x]
}

#[test]
fn vga_into_640_square_is_unscaled_with_80_px_bands() {
    let lb = Letterbox::with_default_input(640, 480).unwrap();
    assert_eq!(lb.scale(), 1.0);
    assert_eq!(lb.resized_size(), (640, 480));
    assert_eq!(lb.pad(), (0, 80));
    assert_eq!(lb.input_size(), (640, 640));
}

#[test]
fn tello_frame_into_640_square_scales_by_two_thirds_with_80_px_bands() {
    let lb = Letterbox::with_default_input(960, 720).unwrap();
    assert!((lb.scale() - 2.0 / 3.0).abs() < 1e-15);
    assert_eq!(lb.resized_size(), (640, 480));
    assert_eq!(lb.pad(), (0, 80));
}

#[test]
fn portrait_and_upscaled_images_are_centred_horizontally() {
    // 480x640 portrait: scale 1, bands left and right.
    let lb = Letterbox::with_default_input(480, 640).unwrap();
    assert_eq!((lb.scale(), lb.resized_size(), lb.pad()), (1.0, (480, 640), (80, 0)));
    // 320x240 is scaled up (scaleup=True) by 2.
    let lb = Letterbox::with_default_input(320, 240).unwrap();
    assert_eq!((lb.scale(), lb.resized_size(), lb.pad()), (2.0, (640, 480), (0, 80)));
}

#[test]
fn odd_padding_puts_the_extra_pixel_bottom_and_rounds_half_to_even() {
    // 4x3 into 2x3: r = 0.5, height 1.5 rounds to 2 (even), pad 1 → top 0, bottom 1.
    let lb = Letterbox::new(4, 3, 2, 3).unwrap();
    assert_eq!((lb.resized_size(), lb.pad()), ((2, 2), (0, 0)));
    // 4x5 into 2x3: height 2.5 rounds to 2 (half-to-even, not 3), pad 1 → top 0.
    let lb = Letterbox::new(4, 5, 2, 3).unwrap();
    assert_eq!((lb.resized_size(), lb.pad()), ((2, 2), (0, 0)));
    // 10x10 into 13x10: width 10, pad 3 → left 1, right 2.
    let lb = Letterbox::new(10, 10, 13, 10).unwrap();
    assert_eq!((lb.resized_size(), lb.pad()), ((10, 10), (1, 0)));
}

#[test]
fn zero_and_huge_sizes_are_rejected() {
    assert!(matches!(
        Letterbox::new(0, 480, 640, 640),
        Err(LetterboxError::BadSize { what: "image", .. })
    ));
    let e = Letterbox::new(640, 480, 640, 0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "letterbox network input size 640x0 is invalid: each side must be in 1..=32768"
    );
    assert!(Letterbox::new(1 << 16, 480, 640, 640).is_err());
}

#[test]
fn box_coordinates_round_trip() {
    for (w, h) in [(960, 720), (640, 480), (480, 640), (1280, 720), (333, 777)] {
        let lb = Letterbox::with_default_input(w, h).unwrap();
        let img = [10.25, 20.5, f64::from(w) - 30.0, f64::from(h) - 1.0];
        let net = lb.map(img);
        let back = lb.unmap(net.map(|v| v as f32));
        for (a, b) in img.iter().zip(back) {
            // f32 in the middle: about 1e-4 px at these magnitudes.
            assert!((a - b).abs() < 1e-3, "{w}x{h}: {img:?} -> {net:?} -> {back:?}");
        }
    }
}

#[test]
fn unmap_of_the_tello_geometry_by_hand() {
    let lb = Letterbox::with_default_input(960, 720).unwrap();
    // Network (64, 80)..(640, 560) is image (96, 0)..(960, 720).
    assert_eq!(lb.unmap([64.0, 80.0, 640.0, 560.0]), [96.0, 0.0, 960.0, 720.0]);
    assert_eq!(lb.map([96.0, 0.0, 960.0, 720.0]), [64.0, 80.0, 640.0, 560.0]);
}

#[test]
fn unmap_clips_to_the_image_and_keeps_nan() {
    let lb = Letterbox::with_default_input(640, 480).unwrap();
    // Reaching into both bands and past the right edge.
    assert_eq!(lb.unmap([-5.0, 10.0, 700.0, 630.0]), [0.0, 0.0, 640.0, 480.0]);
    // Wholly in the top band: zero height.
    let b = lb.unmap([100.0, 10.0, 200.0, 70.0]);
    assert_eq!((b[1], b[3]), (0.0, 0.0));
    assert!(lb.unmap([f32::NAN, 0.0, 1.0, 1.0])[0].is_nan());
}

#[test]
fn padding_is_grey_114_and_unscaled_pixels_are_copied() {
    let (w, h) = (640u32, 480u32);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    // Pixel (3, 0) of the image = (10, 20, 30); it lands at network (3, 80).
    rgb[3 * 3..3 * 3 + 3].copy_from_slice(&[10, 20, 30]);
    let lb = Letterbox::with_default_input(w, h).unwrap();
    let out = lb.apply(&rgb, w, h).unwrap();
    assert_eq!(out.len(), 3 * 640 * 640);
    for c in 0..3 {
        for (x, y) in [(0, 0), (639, 79), (320, 560), (639, 639)] {
            assert_eq!(at(&out, &lb, c, x, y), PAD, "channel {c} at ({x}, {y})");
        }
        assert_eq!(at(&out, &lb, c, 3, 80), (10.0 * (c + 1) as f32) / 255.0);
        assert_eq!(at(&out, &lb, c, 4, 80), 0.0);
    }
}

#[test]
fn upscaled_pixels_are_bilinear_with_half_pixel_centres() {
    // A 2x1 image into 4x4: r = 2, resized 4x2, pad top 1 (rows 0 and 3 are padding).
    // Source x for output x is (x + 0.5) / 2 − 0.5: −0.25 → 0, 0.25, 0.75, 1.25 → 1.
    let rgb = [0u8, 100, 200, 200, 100, 0];
    let lb = Letterbox::new(2, 1, 4, 4).unwrap();
    assert_eq!((lb.resized_size(), lb.pad()), ((4, 2), (0, 1)));
    let out = lb.apply(&rgb, 2, 1).unwrap();
    let expect_r = [0.0, 50.0, 150.0, 200.0];
    let expect_b = [200.0, 150.0, 50.0, 0.0];
    for y in [1, 2] {
        for x in 0..4 {
            assert_eq!(at(&out, &lb, 0, x, y), expect_r[x] / 255.0, "R at ({x}, {y})");
            assert_eq!(at(&out, &lb, 1, x, y), 100.0 / 255.0);
            assert_eq!(at(&out, &lb, 2, x, y), expect_b[x] / 255.0, "B at ({x}, {y})");
        }
    }
    for x in 0..4 {
        assert_eq!(at(&out, &lb, 0, x, 0), PAD);
        assert_eq!(at(&out, &lb, 2, x, 3), PAD);
    }
}

#[test]
fn downscaled_pixel_matches_cv2_inter_linear() {
    // 3x3 → 2x2 (r = 2/3, no padding). Output (0, 0) samples source (0.25, 0.25):
    // cv2.resize(INTER_LINEAR) gives 0.5625·p00 + 0.1875·(p10 + p01) + 0.0625·p11.
    let mut rgb = vec![0u8; 27];
    let set = |rgb: &mut Vec<u8>, x: usize, y: usize, v: u8| rgb[(y * 3 + x) * 3] = v;
    set(&mut rgb, 0, 0, 160);
    set(&mut rgb, 1, 0, 80);
    set(&mut rgb, 0, 1, 16);
    set(&mut rgb, 1, 1, 240);
    let lb = Letterbox::new(3, 3, 2, 2).unwrap();
    let out = lb.apply(&rgb, 3, 3).unwrap();
    let expect = 0.5625 * 160.0 + 0.1875 * (80.0 + 16.0) + 0.0625 * 240.0;
    assert!((at(&out, &lb, 0, 0, 0) - expect / 255.0).abs() < 1e-6);
}

#[test]
fn wrong_image_size_or_buffer_is_an_error_not_a_panic() {
    let lb = Letterbox::with_default_input(4, 2).unwrap();
    let e = lb.apply(&[0; 24], 2, 4).unwrap_err();
    assert!(matches!(e, LetterboxError::ImageSize { got_w: 2, got_h: 4, .. }), "{e}");
    let e = lb.apply(&[0; 23], 4, 2).unwrap_err();
    assert_eq!(e.to_string(), "RGB buffer of a 4x2 image must be 24 bytes, got 23");
    let mut buf = vec![1.0];
    assert!(lb.apply_into(&[0; 25], 4, 2, &mut buf).is_err());
    assert_eq!(buf, [1.0], "untouched on error");
}

#[test]
fn apply_into_reuses_the_buffer() {
    let lb = Letterbox::new(2, 2, 4, 4).unwrap();
    let mut buf = Vec::new();
    lb.apply_into(&[255; 12], 2, 2, &mut buf).unwrap();
    assert!(buf.iter().all(|&v| v == 1.0));
    lb.apply_into(&[0; 12], 2, 2, &mut buf).unwrap();
    assert_eq!(buf.len(), 48);
    assert!(buf.iter().all(|&v| v == 0.0));
}

#[test]
fn the_halving_path_is_bit_identical_to_the_bilinear_formula() {
    // The shipped model's geometry: 640×480 into 320×256, scale ½, 8 rows of padding each side.
    let (w, h) = (640usize, 480usize);
    let mut state = 0x9e37_79b9_u32;
    let rgb: Vec<u8> = (0..w * h * 3)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state >> 24) as u8
        })
        .collect();
    let lb = Letterbox::new(w as u32, h as u32, 320, 256).unwrap();
    let out = lb.apply(&rgb, w as u32, h as u32).unwrap();
    let px = |x: usize, y: usize, c: usize| f32::from(rgb[(y * w + x) * 3 + c]);
    for c in 0..3 {
        for y in 0..240 {
            for x in 0..320 {
                // The general loop's arithmetic for taps (2x, 2x + 1, ½), (2y, 2y + 1, ½).
                let (x0, y0) = (2 * x, 2 * y);
                let top = px(x0, y0, c) + (px(x0 + 1, y0, c) - px(x0, y0, c)) * 0.5;
                let bot = px(x0, y0 + 1, c) + (px(x0 + 1, y0 + 1, c) - px(x0, y0 + 1, c)) * 0.5;
                let want = (top + (bot - top) * 0.5) / 255.0;
                let got = at(&out, &lb, c, x, y + 8);
                assert_eq!(got.to_bits(), want.to_bits(), "channel {c} at ({x}, {y})");
            }
        }
        assert_eq!(at(&out, &lb, c, 17, 3), PAD, "top padding");
        assert_eq!(at(&out, &lb, c, 300, 250), PAD, "bottom padding");
    }
}
