//! A credentials directory: the run's CA, one certificate, key and password per role, the
//! router's user/password dictionary and access-control rules, and a Zenoh config per role and
//! mode for processes started by hand (docs/security.md has the layout).
//!
//! Made by `advswarm keys init` for a deployment, or by `advswarm run` per run. Read back by
//! every process for its own role only; checked before a session opens ([`Layout::check`]), so
//! that missing, foreign or expired credentials stop a process with a message naming its role
//! instead of a refused link.

use super::layout::{Layout, Manifest};
use super::{Role, rights};
use advswarm_experiment::Experiment;
use advswarm_experiment::security::SecurityMode;
use anyhow::Context;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;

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
        roles: roles.iter().map(Role::user).collect(),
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
