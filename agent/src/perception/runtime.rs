//! Finding the ONNX Runtime library and making the one ONNX Runtime environment of the process.
//!
//! `ort` is built with `load-dynamic`: nothing of ONNX Runtime is linked or downloaded at build
//! time, and the shared library is opened when the first detector is loaded. It is looked for in
//! this order:
//!
//! 1. `ORT_DYLIB_PATH`, when set and not empty (relative to the working directory). A path that
//!    is not a file is an error naming it, not a silent fall-through to another library.
//! 2. The project-local Python environment that `scripts/python-env` makes: `.venv` in the
//!    working directory or any directory above it, then in the running executable's directory or
//!    above, the first `.venv` that has
//!    `lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*` (the `onnxruntime==1.31.1`
//!    wheel ships `libonnxruntime.so.1.31.1`, preferred over any other version there).
//!
//! Nothing found is an error that says what to run. The library must be ONNX Runtime 1.31 or
//! newer (`ort` 2.0.0-rc.15 uses its C API version 31); `ort` checks the version and a wrong or
//! broken library is an error too.
//!
//! ONNX Runtime allows one environment per process, and `ort` keeps the library it opened for
//! the life of the process, so [`runtime`] initialises both once and hands out the same
//! [`Runtime`] after that. A failed initialisation is not remembered: nothing was kept open, and a
//! later call (after `scripts/python-env` ran, say) tries again.

use std::ffi::{OsStr, OsString};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock, PoisonError};

use ort::environment::Environment;

/// The environment variable that names the ONNX Runtime library to load.
pub const DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// The ONNX Runtime version the project pins (`scripts/python-env`), and its library's name.
pub const ORT_VERSION: &str = "1.31.1";

/// Where the library is looked for inside a project-local virtual environment, for messages.
const VENV_PATTERN: &str = ".venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*";

/// Why the ONNX Runtime library could not be found or initialised.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RuntimeError {
    /// `ORT_DYLIB_PATH` is set to something that is not a file.
    #[error(
        "{DYLIB_ENV} is set to {path}, which is not a file; point it at libonnxruntime.so.{ORT_VERSION} \
         or unset it to use the one `scripts/python-env` installs into .venv"
    )]
    EnvPathMissing {
        /// The path as set (made absolute against the working directory).
        path: PathBuf,
    },
    /// No library in any of the places looked in.
    #[error(
        "ONNX Runtime not found: run `scripts/python-env` (it installs onnxruntime=={ORT_VERSION} into \
         .venv) or set {DYLIB_ENV} to a libonnxruntime.so.{ORT_VERSION}; looked for {VENV_PATTERN} in: {}",
        list(searched)
    )]
    NotFound {
        /// The `.venv` directories looked in, nearest first.
        searched: Vec<PathBuf>,
    },
    /// The library was found but ONNX Runtime could not be started from it.
    #[error("ONNX Runtime library {path} (from {found_by}) could not be initialised: {message}")]
    Init {
        /// The library.
        path: PathBuf,
        /// How it was found.
        found_by: LibrarySource,
        /// What `ort` or ONNX Runtime said.
        message: String,
    },
}

fn list(paths: &[PathBuf]) -> String {
    if paths.is_empty() {
        return "(nowhere: neither the working directory nor the executable's is known)".into();
    }
    paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
}

/// How the library was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LibrarySource {
    /// From `ORT_DYLIB_PATH`.
    EnvVar,
    /// From a project-local `.venv`.
    Venv,
}

impl fmt::Display for LibrarySource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::EnvVar => write!(f, "{DYLIB_ENV}"),
            Self::Venv => f.write_str(".venv"),
        }
    }
}

/// A library found by [`locate_library`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Located {
    /// Absolute path of the shared library.
    pub path: PathBuf,
    /// How it was found.
    pub source: LibrarySource,
}

/// Where the ONNX Runtime library is, from the value of `ORT_DYLIB_PATH` (`None` or empty: not
/// set), the working directory (for a relative `ORT_DYLIB_PATH`), and the directories whose
/// ancestors are searched for a `.venv`, in order (the process uses the working directory and
/// the executable's directory). Pure apart from reading the file system, so that it can be tested
/// without touching the process's environment.
pub fn locate_library(
    dylib_env: Option<&OsStr>,
    cwd: Option<&Path>,
    search_from: &[PathBuf],
) -> Result<Located, RuntimeError> {
    if let Some(value) = dylib_env.filter(|v| !v.is_empty()) {
        let path = Path::new(value);
        // Absolute here because `ort` would otherwise try the executable's directory first.
        let path = match cwd {
            Some(cwd) if path.is_relative() => cwd.join(path),
            _ => path.to_path_buf(),
        };
        return if path.is_file() {
            Ok(Located { path, source: LibrarySource::EnvVar })
        } else {
            Err(RuntimeError::EnvPathMissing { path })
        };
    }
    let mut searched: Vec<PathBuf> = Vec::new();
    for start in search_from {
        for dir in start.ancestors() {
            let venv = dir.join(".venv");
            if searched.contains(&venv) {
                continue;
            }
            if let Some(path) = library_in_venv(&venv) {
                return Ok(Located { path, source: LibrarySource::Venv });
            }
            searched.push(venv);
        }
    }
    Err(RuntimeError::NotFound { searched })
}

/// The best `libonnxruntime.so*` of one virtual environment: `libonnxruntime.so.1.31.1` when
/// there, else the highest version (several Pythons can each have a wheel). Unreadable
/// directories count as empty: this is a search, and the not-found error lists where it looked.
fn library_in_venv(venv: &Path) -> Option<PathBuf> {
    let lib = venv.join("lib");
    let mut best: Option<((bool, Vec<u64>), PathBuf)> = None;
    for py in read_dir_names(&lib).filter(|n| n.to_string_lossy().starts_with("python3")) {
        let capi = lib.join(py).join("site-packages/onnxruntime/capi");
        for name in read_dir_names(&capi) {
            let Some(key) = library_rank(&name) else { continue };
            let path = capi.join(&name);
            if !path.is_file() {
                continue;
            }
            if best.as_ref().is_none_or(|(k, _)| key > *k) {
                best = Some((key, path));
            }
        }
    }
    best.map(|(_, path)| path)
}

/// For a file name that is ONNX Runtime's main library (`libonnxruntime.so`,
/// `libonnxruntime.so.1.31.1`; not `libonnxruntime_providers_shared.so`), its preference:
/// (is the pinned version, version numbers); `None` for any other file.
fn library_rank(name: &OsStr) -> Option<(bool, Vec<u64>)> {
    let name = name.to_str()?;
    let rest = name.strip_prefix("libonnxruntime.so")?;
    let version = match rest.strip_prefix('.') {
        Some(v) => v,
        None if rest.is_empty() => "",
        None => return None,
    };
    let numbers: Vec<u64> = version.split('.').filter_map(|p| p.parse().ok()).collect();
    Some((version == ORT_VERSION, numbers))
}

fn read_dir_names(dir: &Path) -> impl Iterator<Item = OsString> {
    let mut names: Vec<OsString> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.file_name()))
        .collect();
    // read_dir's order is the file system's; sorted so that ties are decided the same everywhere.
    names.sort();
    names.into_iter()
}

/// The process's ONNX Runtime: the loaded library and its one environment.
#[derive(Debug)]
pub struct Runtime {
    environment: Environment,
    library: Located,
}

impl Runtime {
    /// The environment sessions are created in (`Session::builder(runtime.environment())`).
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// The library that was loaded.
    pub fn library(&self) -> &Path {
        &self.library.path
    }

    /// How the library was found.
    pub fn source(&self) -> LibrarySource {
        self.library.source
    }
}

static RUNTIME: OnceLock<Runtime> = OnceLock::new();
/// Serialises initialisation, so that two threads loading detectors at once do not both try to
/// build an environment (ONNX Runtime refuses the second).
static INIT: Mutex<()> = Mutex::new(());

/// The process's ONNX Runtime, found (see the module docs) and initialised on the first call;
/// later calls return the same one.
pub fn runtime() -> Result<&'static Runtime, RuntimeError> {
    if let Some(rt) = RUNTIME.get() {
        return Ok(rt);
    }
    // Nothing the lock protects can be left half-done by a panic: the OnceLock is set or not.
    let _guard = INIT.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(rt) = RUNTIME.get() {
        return Ok(rt);
    }
    let cwd = std::env::current_dir().ok();
    let exe_dir = std::env::current_exe().ok().and_then(|exe| exe.parent().map(Path::to_path_buf));
    let search_from: Vec<PathBuf> = cwd.iter().chain(exe_dir.iter()).cloned().collect();
    let env_value = std::env::var_os(DYLIB_ENV);
    let located = locate_library(env_value.as_deref(), cwd.as_deref(), &search_from)?;
    let rt = start(located)?;
    tracing::info!(
        library = %rt.library.path.display(),
        found_by = %rt.library.source,
        "ONNX Runtime loaded"
    );
    Ok(RUNTIME.get_or_init(|| rt))
}

/// Opens the library and builds the environment. `ort::init_from` keeps the library only when
/// it loaded and has the right version, so a failure here leaves nothing behind.
fn start(library: Located) -> Result<Runtime, RuntimeError> {
    let fail = |message: String| RuntimeError::Init {
        path: library.path.clone(),
        found_by: library.source,
        message,
    };
    let builder = ort::init_from(&library.path).map_err(|e| fail(e.to_string()))?;
    // Telemetry off: Microsoft's builds would otherwise send usage events from robots.
    let environment = builder
        .with_name("advswarm")
        .with_telemetry(false)
        .build()
        .map_err(|e| fail(e.to_string()))?;
    Ok(Runtime { environment, library })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    fn touch(path: &Path) {
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(path, b"not really a library").unwrap();
    }

    fn capi(venv: &Path, python: &str) -> PathBuf {
        venv.join("lib").join(python).join("site-packages/onnxruntime/capi")
    }

    #[test]
    fn finds_the_pinned_library_in_a_parent_venv() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        let dir = capi(&root.join(".venv"), "python3.11");
        touch(&dir.join("libonnxruntime_providers_shared.so"));
        touch(&dir.join("libonnxruntime.so.1.32.0"));
        touch(&dir.join("libonnxruntime.so.1.31.1"));
        touch(&dir.join("libonnxruntime.so"));
        let deep = root.join("agent/src");
        fs::create_dir_all(&deep).unwrap();
        let found = locate_library(None, Some(&deep), std::slice::from_ref(&deep)).unwrap();
        assert_eq!(found.path, dir.join("libonnxruntime.so.1.31.1"));
        assert_eq!(found.source, LibrarySource::Venv);
    }

    #[test]
    fn without_the_pinned_version_the_highest_wins_and_providers_never() {
        let tmp = tempfile::tempdir().unwrap();
        let venv = tmp.path().join(".venv");
        touch(&capi(&venv, "python3.10").join("libonnxruntime.so.1.31.10"));
        touch(&capi(&venv, "python3.12").join("libonnxruntime.so.1.31.9"));
        touch(&capi(&venv, "python3.12").join("libonnxruntime_providers_shared.so"));
        let from = [tmp.path().to_path_buf()];
        let found = locate_library(None, None, &from).unwrap();
        assert_eq!(found.path, capi(&venv, "python3.10").join("libonnxruntime.so.1.31.10"));

        let only_providers = tempfile::tempdir().unwrap();
        touch(
            &capi(&only_providers.path().join(".venv"), "python3.11")
                .join("libonnxruntime_providers_shared.so"),
        );
        let from = [only_providers.path().to_path_buf()];
        assert!(matches!(locate_library(None, None, &from), Err(RuntimeError::NotFound { .. })));
    }

    #[test]
    fn the_nearest_venv_wins_then_the_executables() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        let near = capi(&root.join("a/.venv"), "python3.11").join("libonnxruntime.so.1.31.1");
        let far = capi(&root.join(".venv"), "python3.11").join("libonnxruntime.so.1.31.1");
        let exe = capi(&root.join("exe/.venv"), "python3.11").join("libonnxruntime.so.1.31.1");
        for p in [&near, &far, &exe] {
            touch(p);
        }
        let (a, bin) = (root.join("a/b"), root.join("exe/bin"));
        fs::create_dir_all(&a).unwrap();
        fs::create_dir_all(&bin).unwrap();
        let from = [a.clone(), bin.clone()];
        assert_eq!(locate_library(None, None, &from).unwrap().path, near);
        // A working directory with no .venv above it: the executable's directory is searched.
        let nowhere = tempfile::tempdir().unwrap();
        let from = [nowhere.path().to_path_buf(), bin];
        assert_eq!(locate_library(None, None, &from).unwrap().path, exe);
    }

    #[test]
    fn not_found_says_what_to_run_and_where_it_looked() {
        let tmp = tempfile::tempdir().unwrap();
        let start = tmp.path().join("x");
        fs::create_dir_all(&start).unwrap();
        let err = locate_library(None, None, std::slice::from_ref(&start)).unwrap_err();
        let RuntimeError::NotFound { searched } = &err else { panic!("{err:?}") };
        assert_eq!(searched[0], start.join(".venv"));
        assert_eq!(searched[1], tmp.path().join(".venv"));
        let msg = err.to_string();
        for part in ["scripts/python-env", "onnxruntime==1.31.1", DYLIB_ENV, VENV_PATTERN] {
            assert!(msg.contains(part), "{part:?} not in {msg}");
        }
        assert!(msg.contains(&start.join(".venv").display().to_string()), "{msg}");
    }

    #[test]
    fn dylib_env_comes_first_and_a_missing_one_is_an_error_naming_it() {
        let tmp = tempfile::tempdir().unwrap();
        let venv_lib =
            capi(&tmp.path().join(".venv"), "python3.11").join("libonnxruntime.so.1.31.1");
        touch(&venv_lib);
        let mine = tmp.path().join("custom/libonnxruntime.so");
        touch(&mine);
        let from = [tmp.path().to_path_buf()];

        let found = locate_library(Some(mine.as_os_str()), None, &from).unwrap();
        assert_eq!(found, Located { path: mine.clone(), source: LibrarySource::EnvVar });
        // Relative to the working directory.
        let found =
            locate_library(Some(OsStr::new("custom/libonnxruntime.so")), Some(tmp.path()), &from);
        assert_eq!(found.unwrap().path, mine);
        // Empty counts as unset, as `ort` itself treats it.
        assert_eq!(locate_library(Some(OsStr::new("")), None, &from).unwrap().path, venv_lib);

        let missing = tmp.path().join("nope/libonnxruntime.so.1.31.1");
        let err = locate_library(Some(missing.as_os_str()), None, &from).unwrap_err();
        assert_eq!(err, RuntimeError::EnvPathMissing { path: missing.clone() });
        let msg = err.to_string();
        assert!(msg.contains(DYLIB_ENV) && msg.contains(&missing.display().to_string()), "{msg}");
        // A directory is not a library either.
        let err = locate_library(Some(tmp.path().as_os_str()), None, &from).unwrap_err();
        assert!(matches!(err, RuntimeError::EnvPathMissing { .. }), "{err:?}");
    }

    #[test]
    fn library_names() {
        let rank = |n: &str| library_rank(OsStr::new(n));
        assert_eq!(rank("libonnxruntime.so.1.31.1"), Some((true, vec![1, 31, 1])));
        assert_eq!(rank("libonnxruntime.so"), Some((false, vec![])));
        assert_eq!(rank("libonnxruntime_providers_shared.so"), None);
        assert_eq!(rank("libonnxruntime.sox"), None);
        assert_eq!(rank("onnxruntime_pybind11_state.so"), None);
        assert!(rank("libonnxruntime.so.1.31.1") > rank("libonnxruntime.so.1.40.0"));
        assert!(rank("libonnxruntime.so.1.31.10") > rank("libonnxruntime.so.1.31.9"));
    }

    /// Needs the project's .venv (scripts/python-env), as every test that runs a model.
    #[test]
    fn runtime_is_made_once() {
        let a = runtime().unwrap_or_else(|e| panic!("{e}"));
        let b = runtime().unwrap_or_else(|e| panic!("{e}"));
        assert!(std::ptr::eq(a, b));
        assert!(a.library().is_file(), "{}", a.library().display());
    }
}
