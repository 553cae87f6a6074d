//! `[security]` of an experiment file: how sessions prove who they are (docs/security.md).

use serde::{Deserialize, Serialize};

/// How sessions prove who they are.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SecurityMode {
    /// No authentication, no access control: anyone who reaches the router may read and write
    /// every key (what a config must ask for, with `mode = "none"`).
    None,
    /// Zenoh's user/password authentication on every link; the role is the user name (the
    /// default: `advswarm run` makes the credentials for each run).
    #[default]
    Usrpwd,
    /// TLS links with client certificates (mTLS) from the run's CA; the role is the certificate's
    /// common name. Every `tcp/` endpoint becomes `tls/`. Passwords too, on every link: a Unix
    /// socket (the network lab's world link) carries no certificate.
    Tls,
}

impl SecurityMode {
    /// The name used in configs and messages.
    pub fn as_str(self) -> &'static str {
        match self {
            SecurityMode::None => "none",
            SecurityMode::Usrpwd => "usrpwd",
            SecurityMode::Tls => "tls",
        }
    }

    /// Whether sessions authenticate and the router enforces rights.
    pub fn is_secure(self) -> bool {
        self != SecurityMode::None
    }

    /// An endpoint as this mode opens it: `tcp/…` becomes `tls/…` with TLS, so one experiment
    /// file serves both; other links (Unix sockets) are left as they are.
    pub fn endpoint(self, endpoint: &str) -> String {
        match (self, endpoint.strip_prefix("tcp/")) {
            (SecurityMode::Tls, Some(rest)) => format!("tls/{rest}"),
            _ => endpoint.to_owned(),
        }
    }
}

impl std::fmt::Display for SecurityMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `[security]` of an experiment file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SecuritySection {
    /// `usrpwd` (default), `tls` or `none`.
    pub mode: SecurityMode,
    /// A directory made by `advswarm keys init` for this experiment; a relative path is relative
    /// to the working directory. Absent: `advswarm run` and `advswarm fly` make credentials for
    /// the run in its directory (`credentials/`), valid for `PER_RUN_DAYS`.
    pub credentials: Option<String>,
}
