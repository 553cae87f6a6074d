//! A role's credentials as Zenoh configuration keys — the same keys whether they are inserted
//! into a session's configuration ([`secure`]) or written into the per-role JSON5 files that a
//! hand-started process can use as they are (`--zenoh-config DIR/<role>/zenoh-<mode>.json5`).

use super::layout::Layout;
use super::{Identity, Role};
use crate::BusContext;
use advswarm_experiment::security::SecurityMode;
use anyhow::Context;
use serde_json::{Value, json};

/// The Zenoh keys (`a/b/c` paths) and values that give `role` its identity in `mode`; for the
/// router also the dictionary, its listening certificate and the access-control rules.
pub fn role_keys(
    layout: &Layout,
    role: &Role,
    mode: SecurityMode,
) -> anyhow::Result<Vec<(String, Value)>> {
    let path = |p: std::path::PathBuf| Value::String(p.to_string_lossy().into_owned());
    let router = role.is_router();
    let mut keys = Vec::new();
    if mode.is_secure() {
        // Its name and password on every link it opens; a router checks them on every link it
        // accepts. With tls too: a Unix-socket link (the network lab's world link) carries no
        // certificate, and the password is what names its role there.
        keys.push(("transport/auth/usrpwd/user".into(), json!(role.user())));
        keys.push(("transport/auth/usrpwd/password".into(), json!(layout.read_password(role)?)));
        if router {
            keys.push(("transport/auth/usrpwd/dictionary_file".into(), path(layout.dictionary())));
        }
    }
    match mode {
        SecurityMode::None | SecurityMode::Usrpwd => {}
        SecurityMode::Tls => {
            let tls = "transport/link/tls";
            keys.push((format!("{tls}/root_ca_certificate"), path(layout.ca_cert())));
            keys.push((format!("{tls}/enable_mtls"), json!(true)));
            keys.push((format!("{tls}/verify_name_on_connect"), json!(true)));
            keys.push((format!("{tls}/connect_certificate"), path(layout.cert(role))));
            keys.push((format!("{tls}/connect_private_key"), path(layout.key(role))));
            if router {
                keys.push((format!("{tls}/listen_certificate"), path(layout.cert(role))));
                keys.push((format!("{tls}/listen_private_key"), path(layout.key(role))));
            }
            // A link is closed when the certificate on its other end expires.
            keys.push((format!("{tls}/close_link_on_expiration"), json!(true)));
        }
    }
    if router && mode.is_secure() {
        let acl = layout.access_control();
        let text = std::fs::read_to_string(&acl).with_context(|| {
            format!("the router's access control: cannot read {}", acl.display())
        })?;
        let rules: Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not an access-control section", acl.display()))?;
        keys.push(("access_control".into(), rules));
    }
    Ok(keys)
}

/// A whole JSON5 configuration for `role` in `mode` (client, or router, with scouting off as
/// ours are): what `advswarm keys init` writes beside the role's credentials.
pub fn role_config(layout: &Layout, role: &Role, mode: SecurityMode) -> anyhow::Result<Value> {
    let mut cfg = json!({
        "mode": if role.is_router() { "router" } else { "client" },
        "scouting": { "multicast": { "enabled": false } },
    });
    for (key, value) in role_keys(layout, role, mode)? {
        let mut node = &mut cfg;
        let parts: Vec<&str> = key.split('/').collect();
        for part in &parts[..parts.len() - 1] {
            node = node
                .as_object_mut()
                .context("config paths nest objects")?
                .entry(part.to_string())
                .or_insert_with(|| json!({}));
        }
        node.as_object_mut()
            .context("config paths nest objects")?
            .insert(parts[parts.len() - 1].to_owned(), value);
    }
    Ok(cfg)
}

/// Gives a session's configuration its identity: checks the credentials first (a missing or
/// expired one is an error naming the role), then inserts [`role_keys`].
pub fn secure(cfg: &mut zenoh::Config, identity: &Identity) -> anyhow::Result<()> {
    let layout = Layout::new(&identity.dir);
    layout
        .check(&identity.swarm, &identity.role, identity.mode)
        .with_context(|| format!("{} as role {}", identity.mode, identity.role))?;
    for (key, value) in role_keys(&layout, &identity.role, identity.mode)? {
        cfg.insert_json5(&key, &value.to_string())
            .bus_context(|| format!("zenoh config {key} for role {}", identity.role))?;
    }
    Ok(())
}
