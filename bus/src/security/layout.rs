//! The credentials directory that `advswarm keys init` and `advswarm run` make: where each
//! file is ([`Layout`]), what it was made for ([`Manifest`]), and the checks a process makes of
//! its own credentials before it joins the bus (the swarm, the validity of its certificate).

use super::Role;
use advswarm_experiment::security::SecurityMode;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What `keys init` wrote, for the checks of a process that reads the directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The experiment's swarm: credentials of another swarm are refused.
    pub swarm: String,
    /// Every role that has credentials here.
    pub roles: Vec<String>,
    /// Host names and addresses the router's certificate is valid for.
    pub router_hosts: Vec<String>,
    /// UNIX time of the making, s.
    pub created_unix: i64,
    /// UNIX time after which every certificate here is expired, s.
    pub not_after_unix: i64,
}

/// The paths of a credentials directory.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    dir: PathBuf,
}

impl Layout {
    /// The directory `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Layout { dir: dir.into() }
    }

    /// The CA's certificate, which every TLS process trusts.
    pub fn ca_cert(&self) -> PathBuf {
        self.dir.join("ca.pem")
    }

    /// The CA's private key: only for issuing (no process of a run reads it).
    pub fn ca_key(&self) -> PathBuf {
        self.dir.join("ca-key.pem")
    }

    /// The router's `user:password` dictionary.
    pub fn dictionary(&self) -> PathBuf {
        self.dir.join("usrpwd.txt")
    }

    /// The router's Zenoh `access_control` section (JSON5).
    pub fn access_control(&self) -> PathBuf {
        self.dir.join("access-control.json5")
    }

    /// `manifest.json`.
    pub fn manifest(&self) -> PathBuf {
        self.dir.join("manifest.json")
    }

    /// A role's own directory.
    pub fn role_dir(&self, role: &Role) -> PathBuf {
        self.dir.join(role.user())
    }

    /// A role's certificate (its common name is the role's name).
    pub fn cert(&self, role: &Role) -> PathBuf {
        self.role_dir(role).join("cert.pem")
    }

    /// A role's private key.
    pub fn key(&self, role: &Role) -> PathBuf {
        self.role_dir(role).join("key.pem")
    }

    /// A role's password.
    pub fn password(&self, role: &Role) -> PathBuf {
        self.role_dir(role).join("password")
    }

    /// A role's Zenoh configuration for a mode, ready for `--zenoh-config`.
    pub fn zenoh_config(&self, role: &Role, mode: SecurityMode) -> PathBuf {
        self.role_dir(role).join(format!("zenoh-{mode}.json5"))
    }

    /// The manifest, read.
    pub fn read_manifest(&self) -> anyhow::Result<Manifest> {
        let path = self.manifest();
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "no credentials in {}: cannot read {} (make them with advswarm keys init)",
                self.dir.display(),
                path.display()
            )
        })?;
        serde_json::from_str(&text).with_context(|| format!("{} is not a manifest", path.display()))
    }

    /// Checks, before a session opens, that `role` has credentials here for `swarm` and that
    /// its certificate and the CA's are valid now. The error names the role and the file.
    pub fn check(&self, swarm: &str, role: &Role, mode: SecurityMode) -> anyhow::Result<()> {
        let manifest = self.read_manifest()?;
        anyhow::ensure!(
            manifest.swarm == swarm,
            "{}: credentials for swarm {:?}, not this experiment's {:?}",
            self.dir.display(),
            manifest.swarm,
            swarm
        );
        anyhow::ensure!(
            manifest.roles.contains(&role.user()),
            "{}: no credentials for role {role} (it has {})",
            self.dir.display(),
            manifest.roles.join(", ")
        );
        match mode {
            SecurityMode::None => {}
            SecurityMode::Usrpwd => {
                self.read_password(role)?;
            }
            SecurityMode::Tls => {
                self.read_password(role)?;
                let now = now_unix();
                let ca = read_cert(&self.ca_cert())?;
                ca.valid_at(now, &self.ca_cert())?;
                let mine = read_cert(&self.cert(role))?;
                mine.valid_at(now, &self.cert(role))?;
                anyhow::ensure!(
                    mine.common_name == role.user(),
                    "{}: the certificate is {:?}'s, not role {role}'s",
                    self.cert(role).display(),
                    mine.common_name
                );
                let key = self.key(role);
                anyhow::ensure!(key.is_file(), "role {role}: no private key {}", key.display());
            }
        }
        Ok(())
    }

    /// A role's password.
    pub fn read_password(&self, role: &Role) -> anyhow::Result<String> {
        let path = self.password(role);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("role {role}: cannot read its password {}", path.display()))?;
        let password = text.trim().to_owned();
        anyhow::ensure!(!password.is_empty(), "role {role}: {} is empty", path.display());
        Ok(password)
    }
}

/// What the checks read of a certificate.
#[derive(Debug, Clone, PartialEq)]
pub struct CertFacts {
    /// Its subject's common name.
    pub common_name: String,
    /// Valid from, UNIX s.
    pub not_before: i64,
    /// Valid until, UNIX s.
    pub not_after: i64,
}

impl CertFacts {
    /// An error unless valid at `now`.
    pub fn valid_at(&self, now: i64, path: &Path) -> anyhow::Result<()> {
        anyhow::ensure!(
            now <= self.not_after,
            "{} ({}) expired {} s ago: make new credentials (advswarm keys init)",
            path.display(),
            self.common_name,
            now - self.not_after
        );
        anyhow::ensure!(
            now >= self.not_before,
            "{} ({}) is not valid for another {} s (is this host's clock right?)",
            path.display(),
            self.common_name,
            self.not_before - now
        );
        Ok(())
    }
}

/// Reads a PEM certificate's common name and validity.
pub fn read_cert(path: &Path) -> anyhow::Result<CertFacts> {
    let bytes = std::fs::read(path)
        .with_context(|| format!("cannot read the certificate {}", path.display()))?;
    let (_, pem) = x509_parser::pem::parse_x509_pem(&bytes)
        .map_err(|e| anyhow::anyhow!("{} is not a PEM certificate: {e}", path.display()))?;
    let cert = pem
        .parse_x509()
        .map_err(|e| anyhow::anyhow!("{} is not an X.509 certificate: {e}", path.display()))?;
    let common_name = cert
        .subject()
        .iter_common_name()
        .next()
        .and_then(|cn| cn.as_str().ok())
        .unwrap_or_default()
        .to_owned();
    let validity = cert.validity();
    Ok(CertFacts {
        common_name,
        not_before: validity.not_before.timestamp(),
        not_after: validity.not_after.timestamp(),
    })
}

/// The current UNIX time, s.
pub fn now_unix() -> i64 {
    time::OffsetDateTime::now_utc().unix_timestamp()
}
