//! Native Pinocchio as a same-run anchor: builds `benches/anchors/pinocchio/pinbench.cpp` once
//! against the pip package `pin` (cached under the Cargo target directory) and drives it as a
//! child process, one timed batch per request, so that the caller can interleave hfpc's
//! batches with Pinocchio's on the same states.
//!
//! The Python environment: `HFPC_PINOCCHIO_VENV` (a virtual environment that has `pin`,
//! `cmeel-eigen` and `cmeel-urdfdom-headers`), else `<target>/pinocchio-anchor/venv`, created
//! with `python3 -m venv` and `pip install` of [`PIP_PACKAGES`] the first time. Every failure
//! is returned as a sentence saying what failed; there is no fallback figure.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use super::{anchor_root, run_logged, LineServer};

/// Pinocchio 4.1 from PyPI with the headers the C++ build needs.
pub const PIP_PACKAGES: [&str; 3] = ["pin==4.1.0", "cmeel-eigen", "cmeel-urdfdom-headers"];

const SOURCE: &str = include_str!("pinocchio/pinbench.cpp");
const BUILD_SH: &str = include_str!("pinocchio/build.sh");

fn recipe_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/anchors/pinocchio")
}

/// The built anchor: the probe binary and the Python that exports models for it.
pub struct Prepared {
    python: PathBuf,
    binary: PathBuf,
    /// `pinocchio.__version__`.
    pub version: String,
    dir: PathBuf,
}

fn venv_python(venv: &Path) -> PathBuf {
    venv.join("bin/python")
}

fn pinocchio_version(python: &Path) -> Option<String> {
    let out = Command::new(python)
        .args(["-c", "import pinocchio; print(pinocchio.__version__)"])
        .stderr(Stdio::null())
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Finds or creates the virtual environment and builds the probe if its source, build script
/// or Pinocchio version changed since the cached build.
pub fn prepare() -> Result<Prepared, String> {
    let dir = anchor_root()?.join("pinocchio-anchor");
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let venv = match std::env::var_os("HFPC_PINOCCHIO_VENV") {
        Some(v) => PathBuf::from(v),
        None => dir.join("venv"),
    };
    let python = venv_python(&venv);
    let version = match pinocchio_version(&python) {
        Some(v) => v,
        None => {
            if std::env::var_os("HFPC_PINOCCHIO_VENV").is_some() {
                return Err(format!(
                    "HFPC_PINOCCHIO_VENV={} has no importable pinocchio",
                    venv.display()
                ));
            }
            eprintln!(
                "pinocchio anchor: creating {} and installing {} (once)",
                venv.display(),
                PIP_PACKAGES.join(" ")
            );
            run_logged(
                Command::new("python3").args(["-m", "venv"]).arg(&venv),
                "python3 -m venv",
            )?;
            run_logged(
                Command::new(&python)
                    .args([
                        "-m",
                        "pip",
                        "install",
                        "--quiet",
                        "--disable-pip-version-check",
                    ])
                    .args(PIP_PACKAGES),
                "pip install of the Pinocchio packages",
            )?;
            pinocchio_version(&python)
                .ok_or_else(|| "pinocchio still not importable after pip install".to_string())?
        }
    };
    let binary = dir.join("pinbench");
    let stamp = dir.join("pinbench.stamp");
    let want = format!("{version}\n{BUILD_SH}\n{SOURCE}");
    let cached = binary.exists() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(&want);
    if !cached {
        eprintln!("pinocchio anchor: compiling pinbench.cpp against Pinocchio {version} (once; about 4 min on 2 cores)");
        let _ = std::fs::remove_file(&stamp);
        run_logged(
            Command::new("bash")
                .arg(recipe_dir().join("build.sh"))
                .arg(&venv)
                .arg(&binary),
            "g++ build of pinbench.cpp",
        )?;
        std::fs::write(&stamp, &want)
            .map_err(|e| format!("cannot write {}: {e}", stamp.display()))?;
    }
    Ok(Prepared {
        python,
        binary,
        version,
        dir,
    })
}

/// A running probe for one model.
pub type Pinocchio = LineServer;

/// A model exported for the probe, with its state sequence: every [`Exported::spawn`] starts
/// a new probe process on it (a new address-space layout).
pub struct Exported {
    binary: PathBuf,
    model: PathBuf,
    seq_path: PathBuf,
    nv: usize,
}

impl Exported {
    /// Starts a probe process on the exported model.
    pub fn spawn(&self) -> Result<Pinocchio, String> {
        LineServer::spawn(
            Command::new(&self.binary)
                .arg(&self.model)
                .arg(&self.seq_path),
            &format!("ready {}", self.nv),
            "pinbench",
        )
    }
}

impl Prepared {
    /// Exports `urdf` (with `locks`, as `pinocchio.buildReducedModel`) with the states in `seq`
    /// (see pinbench.cpp for the format), for probes started by [`Exported::spawn`].
    pub fn export(
        &self,
        name: &str,
        urdf: &Path,
        locks: &[String],
        seq: &str,
        nv: usize,
    ) -> Result<Exported, String> {
        let model = self.dir.join(format!("{name}.model.txt"));
        let seq_path = self.dir.join(format!("{name}.seq.txt"));
        std::fs::write(&seq_path, seq)
            .map_err(|e| format!("cannot write {}: {e}", seq_path.display()))?;
        let out = Command::new(&self.python)
            .arg(recipe_dir().join("export_model.py"))
            .arg(urdf)
            .arg(&model)
            .args(locks)
            .output()
            .map_err(|e| format!("cannot run {}: {e}", self.python.display()))?;
        if !out.status.success() {
            return Err(format!(
                "export_model.py failed on {}: {}",
                urdf.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(Exported {
            binary: self.binary.clone(),
            model,
            seq_path,
            nv,
        })
    }
}
