//! A credentials directory: the run's CA, one certificate, key and password per role, the
//! router's user/password dictionary and access-control rules, and a Zenoh config per role and
//! mode for processes started by hand (docs/security.md has the layout).
//!
//! Made by `advswarm keys init` for a deployment, or by `advswarm run` per run. Read back by
//! every process for its own role only; checked before a session opens ([`Layout::check`]), so
//! that missing, foreign or expired credentials stop a process with a message naming its role
//! instead of a refused link.

use super::{Role, rights};
use advswarm_experiment::Experiment;
use advswarm_experiment::security::SecurityMode;
use anyhow::Context;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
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

/// What to make.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Days every certificate is valid from now.
    pub days: u32,
    /// Host names and addresses (besides localhost, 127.0.0.1, ::1) the router's certificate is
    /// valid for: every address other hosts reach a router on.
    pub router_hosts: Vec<String>,
}

/// Makes credentials for every role of `exp` in `dir` (created; existing credentials there are
/// replaced, which rotates them all): a new CA, and per role a key, a certificate signed by it and a
/// password; the router's dictionary and access-control rules; a Zenoh config per role and mode.
pub fn make(exp: &Experiment, dir: &Path, plan: &Plan) -> anyhow::Result<Manifest> {
    anyhow::ensure!(plan.days >= 1, "credentials must be valid for at least a day");
    let layout = Layout::new(dir);
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let now = time::OffsetDateTime::now_utc();
    // An hour back, so a host whose clock is a little behind still accepts them.
    let not_before = now - time::Duration::hours(1);
    let not_after = now + time::Duration::days(i64::from(plan.days));

    let ca_key = KeyPair::generate().context("cannot make the CA's key")?;
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.distinguished_name.push(DnType::CommonName, format!("advswarm {} CA", exp.swarm()));
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    ca.not_before = not_before;
    ca.not_after = not_after;
    let ca_cert = ca.self_signed(&ca_key).context("cannot sign the CA's certificate")?;
    write_public(&layout.ca_cert(), ca_cert.pem().as_bytes())?;
    write_secret(&layout.ca_key(), ca_key.serialize_pem().as_bytes())?;
    let issuer = Issuer::new(ca, ca_key);

    for h in &plan.router_hosts {
        anyhow::ensure!(
            is_host(h),
            "router host {h:?} is neither an IP address nor a host name (letters, digits, '-', '.')"
        );
    }
    let mut router_hosts: Vec<String> = ["localhost", "127.0.0.1", "::1"].map(String::from).into();
    for h in &plan.router_hosts {
        if !router_hosts.contains(h) {
            router_hosts.push(h.clone());
        }
    }
    let roles = Role::all(exp);
    let mut dictionary = String::new();
    for role in &roles {
        let name = role.user();
        std::fs::create_dir_all(layout.role_dir(role))
            .with_context(|| format!("cannot create {}", layout.role_dir(role).display()))?;
        let key = KeyPair::generate().with_context(|| format!("cannot make {name}'s key"))?;
        // Routers serve (and connect to other routers); everyone else connects.
        let sans = if role.is_router() { router_hosts.clone() } else { vec![name.clone()] };
        let mut p = CertificateParams::new(sans).with_context(|| {
            format!("role {name}: a bad host name among {:?}", plan.router_hosts)
        })?;
        p.distinguished_name.push(DnType::CommonName, name.clone());
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ClientAuth];
        if role.is_router() {
            p.extended_key_usages.push(ExtendedKeyUsagePurpose::ServerAuth);
        }
        p.not_before = not_before;
        p.not_after = not_after;
        let cert = p
            .signed_by(&key, &issuer)
            .with_context(|| format!("cannot sign {name}'s certificate"))?;
        write_public(&layout.cert(role), cert.pem().as_bytes())?;
        write_secret(&layout.key(role), key.serialize_pem().as_bytes())?;
        let password = random_password();
        write_secret(&layout.password(role), format!("{password}\n").as_bytes())?;
        dictionary.push_str(&format!("{name}:{password}\n"));
    }
    write_secret(&layout.dictionary(), dictionary.as_bytes())?;
    let acl = rights::access_control(exp)?;
    write_public(&layout.access_control(), serde_json::to_string_pretty(&acl)?.as_bytes())?;
    let manifest = Manifest {
        swarm: exp.swarm().as_str().to_owned(),
        roles: roles.iter().map(Role::name).collect(),
        router_hosts,
        created_unix: now.unix_timestamp(),
        not_after_unix: not_after.unix_timestamp(),
    };
    for role in &roles {
        for mode in [SecurityMode::Usrpwd, SecurityMode::Tls] {
            let cfg = super::zenoh_config::role_config(&layout, role, mode)?;
            write_secret(
                &layout.zenoh_config(role, mode),
                serde_json::to_string_pretty(&cfg)?.as_bytes(),
            )?;
        }
    }
    write_public(&layout.manifest(), serde_json::to_string_pretty(&manifest)?.as_bytes())?;
    Ok(manifest)
}

/// Whether `h` can name a router in its certificate: an IP address, or a DNS name of labels of
/// letters, digits and inner hyphens (rcgen would take any string, and a client would then
/// never match it).
fn is_host(h: &str) -> bool {
    if h.parse::<std::net::IpAddr>().is_ok() {
        return true;
    }
    !h.is_empty()
        && h.len() <= 253
        && h.split('.').all(|label| {
            !label.is_empty()
                && label.len() <= 63
                && label.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                && !label.starts_with('-')
                && !label.ends_with('-')
        })
}

/// 32 hex digits from the thread's CSPRNG (ChaCha, seeded from the OS).
fn random_password() -> String {
    let bytes: [u8; 16] = rand::random();
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn write_public(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    advswarm_experiment::atomic::write_atomic(path, bytes)
}

/// Writes a file only its owner may read (0600), replacing any old one.
fn write_secret(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let _ = std::fs::remove_file(path);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    f.write_all(bytes).with_context(|| format!("cannot write {}", path.display()))
}
