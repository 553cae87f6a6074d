//! ONNX Runtime discovery through the process's real environment: `ORT_DYLIB_PATH` naming a
//! missing file or a file that is not a library, then unset so that the project's .venv is found.
//!
//! A test binary of its own with one test, because the environment variable is process-wide and
//! the ONNX Runtime library, once loaded, stays for the life of the process: the failures must
//! come before the success, in this order, with no other test running beside them.

use std::path::{Path, PathBuf};

use advswarm_agent::perception::runtime::{self, DYLIB_ENV, LibrarySource, RuntimeError};
use advswarm_agent::perception::{Detector, DetectorConfig, DetectorError};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/onnx").join(name)
}

#[test]
fn dylib_path_errors_then_the_venv() {
    let cfg = DetectorConfig { model: fixture("yolov5-2class.onnx"), ..DetectorConfig::default() };

    let missing =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("no-such-dir/libonnxruntime.so.1.31.1");
    // SAFETY: the only test of this binary, and no ONNX Runtime thread exists yet, so nothing
    // reads the environment concurrently.
    unsafe { std::env::set_var(DYLIB_ENV, &missing) };
    let err = runtime::runtime().unwrap_err();
    assert_eq!(err, RuntimeError::EnvPathMissing { path: missing.clone() });
    let err = Detector::load(&cfg).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, DetectorError::Runtime(RuntimeError::EnvPathMissing { .. })), "{err:?}");
    assert!(msg.contains(DYLIB_ENV) && msg.contains(&missing.display().to_string()), "{msg}");

    // A file that is not a shared library: an error naming it, not a panic.
    let not_a_library = fixture("garbage.onnx");
    // SAFETY: as above.
    unsafe { std::env::set_var(DYLIB_ENV, &not_a_library) };
    let err = runtime::runtime().unwrap_err();
    let RuntimeError::Init { path, found_by, message } = &err else { panic!("{err:?}") };
    assert_eq!((path, *found_by), (&not_a_library, LibrarySource::EnvVar));
    assert!(!message.is_empty());
    assert!(err.to_string().contains("garbage.onnx"), "{err}");

    // Unset: the .venv that scripts/python-env makes, and the failures above left nothing behind.
    // SAFETY: as above.
    unsafe { std::env::remove_var(DYLIB_ENV) };
    let rt = runtime::runtime().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rt.source(), LibrarySource::Venv);
    assert!(rt.library().to_string_lossy().contains(".venv"), "{}", rt.library().display());
    let mut det = Detector::load(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let out = det.detect(&vec![0; 64 * 64 * 3], 64, 64).unwrap_or_else(|e| panic!("{e}"));
    assert!(out.detections.is_empty());
    // Once loaded, the same runtime whatever the variable says now.
    // SAFETY: ONNX Runtime's threads do not read the environment; this test is alone.
    unsafe { std::env::set_var(DYLIB_ENV, &missing) };
    assert!(std::ptr::eq(runtime::runtime().unwrap_or_else(|e| panic!("{e}")), rt));
}
