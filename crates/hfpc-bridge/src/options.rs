//! The options of a bridge (the `[bridge]` section of a deployment, docs/deploy.md), validated
//! with the config key in every refusal, and the Zenoh configuration they make.

use crate::keys::Carried;
use crate::BridgeError;
use std::path::PathBuf;
use std::str::FromStr;
use zenoh::config::EndPoint;

/// Zenoh's session mode (`bridge.mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Sessions talk to each other directly (two hosts, or a lab of peers).
    Peer,
    /// The session goes through a Zenoh router (`bridge.connect` names it).
    Client,
}

impl Mode {
    /// Parse `peer` / `client`.
    pub fn parse(s: &str) -> Option<Mode> {
        match s {
            "peer" => Some(Mode::Peer),
            "client" => Some(Mode::Client),
            _ => None,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
        }
    }
}

/// What a bridge does on the wire.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeOptions {
    /// Session mode.
    pub mode: Mode,
    /// Endpoints this side listens on (`tcp/HOST:PORT`).
    pub listen: Vec<String>,
    /// Endpoints this side connects to.
    pub connect: Vec<String>,
    /// Multicast and gossip scouting (off: only the endpoints above are reached).
    pub scouting: bool,
    /// Services carried.
    pub services: Vec<Carried>,
    /// Whether the robot's bridge forwards an enable from a remote host (an e-stop always is).
    pub allow_remote_commands: bool,
    /// A Zenoh configuration file (JSON5) the session starts from: access control, TLS
    /// certificates, timeouts. The keys above override its mode, endpoints and scouting.
    pub zenoh_config: Option<PathBuf>,
}

impl Default for BridgeOptions {
    fn default() -> Self {
        BridgeOptions {
            mode: Mode::Peer,
            listen: Vec::new(),
            connect: Vec::new(),
            scouting: false,
            services: Carried::DEFAULT.to_vec(),
            allow_remote_commands: false,
            zenoh_config: None,
        }
    }
}

/// Parse and check one endpoint of `key` (TCP is the one link compiled in).
fn check_endpoint(key: String, text: &str) -> Result<(), BridgeError> {
    let ep = EndPoint::from_str(text).map_err(|e| {
        BridgeError::option(
            key.clone(),
            format!("`{text}` is not a Zenoh endpoint (tcp/HOST:PORT): {e}"),
        )
    })?;
    let proto = ep.protocol();
    if proto.as_str() != "tcp" {
        return Err(BridgeError::option(
            key,
            format!(
                "`{text}`: only tcp/ endpoints are compiled into hfpc (got `{}`)",
                proto.as_str()
            ),
        ));
    }
    Ok(())
}

impl BridgeOptions {
    /// Parse the names of `bridge.services`.
    pub fn parse_services(names: &[String]) -> Result<Vec<Carried>, BridgeError> {
        names
            .iter()
            .enumerate()
            .map(|(i, n)| {
                Carried::parse(n).ok_or_else(|| {
                    let known: Vec<&str> = Carried::ALL.iter().map(|c| c.name()).collect();
                    BridgeError::option(
                        format!("bridge.services[{i}]"),
                        format!("unknown service `{n}` (one of {})", known.join(", ")),
                    )
                })
            })
            .collect()
    }

    /// Check every option; the error names the key.
    pub fn validate(&self) -> Result<(), BridgeError> {
        for (i, e) in self.listen.iter().enumerate() {
            check_endpoint(format!("bridge.listen[{i}]"), e)?;
        }
        for (i, e) in self.connect.iter().enumerate() {
            check_endpoint(format!("bridge.connect[{i}]"), e)?;
        }
        if self.listen.is_empty() && self.connect.is_empty() && !self.scouting {
            return Err(BridgeError::option(
                "bridge.connect",
                "with scouting off a bridge needs an endpoint to listen on or connect to \
                 (bridge.listen / bridge.connect)",
            ));
        }
        if self.mode == Mode::Client && self.connect.is_empty() && !self.scouting {
            return Err(BridgeError::option(
                "bridge.connect",
                "a client connects to a router: name it (tcp/HOST:PORT)",
            ));
        }
        if self.services.is_empty() {
            return Err(BridgeError::option(
                "bridge.services",
                "carries nothing: name at least one service",
            ));
        }
        if let Some(p) = &self.zenoh_config {
            if !p.is_file() {
                return Err(BridgeError::option(
                    "bridge.zenoh_config",
                    format!("{} is not a readable file", p.display()),
                ));
            }
        }
        Ok(())
    }

    /// The Zenoh configuration of these options.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, BridgeError> {
        self.validate()?;
        let mut c = match &self.zenoh_config {
            Some(p) => zenoh::Config::from_file(p).map_err(|e| {
                BridgeError::option("bridge.zenoh_config", format!("{}: {e}", p.display()))
            })?,
            None => zenoh::Config::default(),
        };
        let json = |v: &[String]| {
            let quoted: Vec<String> = v.iter().map(|s| format!("\"{s}\"")).collect();
            format!("[{}]", quoted.join(","))
        };
        let set = |c: &mut zenoh::Config, key: &str, value: String, option: &str| {
            c.insert_json5(key, &value)
                .map_err(|e| BridgeError::option(option, format!("{value}: {e}")))
        };
        set(
            &mut c,
            "mode",
            format!("\"{}\"", self.mode.name()),
            "bridge.mode",
        )?;
        set(
            &mut c,
            "listen/endpoints",
            json(&self.listen),
            "bridge.listen",
        )?;
        set(
            &mut c,
            "connect/endpoints",
            json(&self.connect),
            "bridge.connect",
        )?;
        let scouting = self.scouting.to_string();
        set(
            &mut c,
            "scouting/multicast/enabled",
            scouting.clone(),
            "bridge.scouting",
        )?;
        set(
            &mut c,
            "scouting/gossip/enabled",
            scouting,
            "bridge.scouting",
        )?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(f: impl FnOnce(&mut BridgeOptions)) -> BridgeOptions {
        let mut o = BridgeOptions {
            connect: vec!["tcp/127.0.0.1:7447".into()],
            ..Default::default()
        };
        f(&mut o);
        o
    }

    fn refusal(o: &BridgeOptions) -> String {
        o.validate().unwrap_err().to_string()
    }

    #[test]
    fn bad_options_name_the_key() {
        assert!(with(|_| {}).validate().is_ok());
        let e = refusal(&with(|o| o.connect = vec!["udp/127.0.0.1:7447".into()]));
        assert!(
            e.starts_with("bridge.connect[0]: ") && e.contains("only tcp/"),
            "{e}"
        );
        let e = refusal(&with(|o| o.listen = vec!["nonsense".into()]));
        assert!(e.starts_with("bridge.listen[0]: "), "{e}");
        let e = refusal(&with(|o| o.connect.clear()));
        assert!(e.starts_with("bridge.connect: "), "{e}");
        let e = refusal(&with(|o| o.services.clear()));
        assert!(e.starts_with("bridge.services: "), "{e}");
        let e = refusal(&with(|o| {
            o.zenoh_config = Some("/nonexistent.json5".into())
        }));
        assert!(e.starts_with("bridge.zenoh_config: "), "{e}");
        let e = BridgeOptions::parse_services(&["joint_state".into(), "torque".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("bridge.services[1]: unknown service `torque`"),
            "{e}"
        );
    }

    #[test]
    fn the_zenoh_config_has_scouting_off_and_the_endpoints() {
        let c = with(|o| o.listen = vec!["tcp/127.0.0.1:0".into()])
            .zenoh_config()
            .unwrap();
        let text = format!("{c}");
        assert!(text.contains("tcp/127.0.0.1:7447"), "{text}");
        assert_eq!(
            c.get_json("scouting/multicast/enabled").unwrap(),
            "false",
            "multicast scouting off"
        );
        assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
    }
}
