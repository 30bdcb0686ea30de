//! `[zenoh.tls]` and `[zenoh.access]`: mutual TLS between the nodes of a cell, and the Zenoh
//! access-control list each node enforces on what crosses its links.
//!
//! Identities are the common names of the nodes' certificates (issued by `agile-station certs`):
//! a robot's is its `robot_id`, a station's its name. With `[zenoh.access]` a node denies
//! everything by default and allows, per identity:
//! - on a robot: the stations may query its `cmd`, `model`, `frame` and `estop`, operators only
//!   its `estop`; stations, viewers and operators may
//!   subscribe and receive what it publishes under its own key space (`agile/robot/<id>/**`);
//!   its cameras may publish frames to it under `agile/camera/<id>/**`;
//! - on a station: each listed robot may publish, reply and declare only under its own key
//!   space; the station may query robots and subscribe to them.
//!
//! Zenoh matches a rule when the rule's key expression *includes* the message's, so a wildcard
//! query (`agile/robot/*/cmd`) is included in no robot's rule and is dropped.

use super::Invalid;
use crate::keyexpr::{RobotId, Topic, PREFIX};
use crate::wire::camera::CAMERA_PREFIX;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::path::PathBuf;

/// `[zenoh.tls]`: this node's certificate, its key and the cell's CA, for mutual TLS on `tls/`
/// endpoints (both listening and connecting).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsConfig {
    /// The CA certificate every peer's certificate must chain to (PEM).
    pub ca: PathBuf,
    /// This node's certificate (PEM); its common name is this node's identity.
    pub cert: PathBuf,
    /// This node's private key (PEM, kept 0600).
    pub key: PathBuf,
    /// Check, when connecting, that the peer's certificate names the host dialled.
    #[serde(default = "yes")]
    pub verify_name: bool,
}

fn yes() -> bool {
    true
}

/// `[zenoh.access]`: the identities (certificate common names) this node lets in, by role.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AccessConfig {
    /// Stations: on a robot, who may command it, deploy to it and take frames.
    pub stations: Vec<String>,
    /// Robots: on a station, whose telemetry it takes (each only under its own id).
    pub robots: Vec<String>,
    /// Read-only observers (dashboards): telemetry, no queries.
    pub viewers: Vec<String>,
    /// On a robot, the camera nodes whose frames it takes (each under its own camera id).
    pub cameras: Vec<String>,
    /// Operators (a pendant, a line controller, a person's laptop): any robot's `estop`, and
    /// telemetry; no `cmd`, no `model`, no `frame`.
    pub operators: Vec<String>,
}

/// Which node a Zenoh configuration is for.
#[derive(Debug, Clone, Copy)]
pub enum Node<'a> {
    /// The edge agent of this robot.
    Robot(&'a RobotId),
    /// A station (recorder, dashboard, deployment).
    Station,
    /// A zenohd router between a fleet's cells and its stations: the one place the policy
    /// holds, since behind a router every node sees only the router's certificate.
    Router,
}

/// A `[zenoh.tls]` file this process cannot read (checked before Zenoh starts, so a missing
/// key mount is named rather than reported as a handshake failure).
#[derive(Debug, thiserror::Error)]
#[error(
    "[zenoh.tls] {what} {}: cannot be read; make it with `agile-station certs` and give this \
     process read access to it (in a container: mount the cell's keys there)",
    path.display()
)]
pub struct TlsFileError {
    /// `ca`, `cert` or `key`.
    pub what: &'static str,
    /// The path configured.
    pub path: PathBuf,
    /// Why it could not be read.
    #[source]
    pub source: std::io::Error,
}

impl TlsConfig {
    /// Reads each configured file once, so a missing, unreadable or empty one (or a folder
    /// where a file belongs: what a container engine mounts for an absent file) stops start-up
    /// by name.
    pub fn check_files(&self) -> Result<(), TlsFileError> {
        for (what, path) in [("ca", &self.ca), ("cert", &self.cert), ("key", &self.key)] {
            let fail = |source| TlsFileError {
                what,
                path: path.clone(),
                source,
            };
            let bytes = std::fs::read(path).map_err(fail)?;
            if !String::from_utf8_lossy(&bytes).contains("-----BEGIN ") {
                return Err(fail(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    "not a PEM file",
                )));
            }
        }
        Ok(())
    }

    /// The `transport/link/tls` settings: this node presents its certificate both ways and
    /// demands one from every peer.
    pub fn json5_entries(&self) -> Vec<(&'static str, String)> {
        let p = |p: &PathBuf| Value::from(p.display().to_string()).to_string();
        vec![
            ("transport/link/tls/root_ca_certificate", p(&self.ca)),
            ("transport/link/tls/listen_certificate", p(&self.cert)),
            ("transport/link/tls/listen_private_key", p(&self.key)),
            ("transport/link/tls/connect_certificate", p(&self.cert)),
            ("transport/link/tls/connect_private_key", p(&self.key)),
            ("transport/link/tls/enable_mtls", "true".into()),
            (
                "transport/link/tls/verify_name_on_connect",
                self.verify_name.to_string(),
            ),
        ]
    }
}

impl AccessConfig {
    pub(crate) fn validate(&self, prefix: &str) -> Result<(), Invalid> {
        let lists = [
            ("stations", &self.stations),
            ("robots", &self.robots),
            ("viewers", &self.viewers),
            ("cameras", &self.cameras),
            ("operators", &self.operators),
        ];
        for (name, list) in lists {
            for (i, id) in list.iter().enumerate() {
                // Robot and camera ids become key chunks; every identity a certificate name.
                if let Err(e) = RobotId::new(id.clone()) {
                    return Err(Invalid::new(
                        &format!("{prefix}.{name}[{i}]"),
                        format!("must be a certificate common name like cell-1 ({e})"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The `access_control` section `node` enforces.
    pub fn access_control(&self, node: Node<'_>) -> Value {
        let mut rules = Vec::new();
        let mut subjects = Vec::new();
        let mut policies = Vec::new();
        let mut policy = |id: &str, names: &[String], rule_ids: &[&str]| {
            if names.is_empty() {
                return;
            }
            subjects.push(json!({ "id": id, "cert_common_names": names }));
            policies.push(json!({ "subjects": [id], "rules": rule_ids }));
        };
        match node {
            Node::Robot(robot) => {
                let own = format!("{PREFIX}/{}/**", robot.as_str());
                let queryables: Vec<String> =
                    [Topic::Cmd, Topic::Model, Topic::Frame, Topic::EStop]
                        .iter()
                        .map(|t| robot.key(*t))
                        .collect();
                rules.push(rule("commands-in", "ingress", &["query"], &queryables));
                rules.push(rule(
                    "estop-in",
                    "ingress",
                    &["query"],
                    &[robot.key(Topic::EStop)],
                ));
                rules.push(rule(
                    "telemetry-out",
                    "egress",
                    &[
                        "put",
                        "delete",
                        "reply",
                        "declare_queryable",
                        "liveliness_token",
                    ],
                    std::slice::from_ref(&own),
                ));
                rules.push(rule(
                    "watchers-in",
                    "ingress",
                    &[
                        "declare_subscriber",
                        "declare_liveliness_subscriber",
                        "liveliness_query",
                    ],
                    &[format!("{PREFIX}/**")],
                ));
                let stations = &self.stations;
                policy(
                    "stations",
                    stations,
                    &["commands-in", "telemetry-out", "watchers-in"],
                );
                policy("viewers", &self.viewers, &["telemetry-out", "watchers-in"]);
                policy(
                    "operators",
                    &self.operators,
                    &["estop-in", "telemetry-out", "watchers-in"],
                );
                self.camera_rules(&mut rules, &mut policy);
            }
            Node::Station => {
                rules.push(rule(
                    "robots-out",
                    "egress",
                    &[
                        "query",
                        "declare_subscriber",
                        "declare_liveliness_subscriber",
                        "liveliness_query",
                    ],
                    &[format!("{PREFIX}/**")],
                ));
                // One rule per robot: each speaks only under its own id.
                for r in &self.robots {
                    let id = format!("robot-{r}-in");
                    rules.push(rule(
                        &id,
                        "ingress",
                        &[
                            "put",
                            "delete",
                            "reply",
                            "declare_queryable",
                            "liveliness_token",
                        ],
                        &[format!("{PREFIX}/{r}/**")],
                    ));
                    policy(
                        &format!("robot-{r}"),
                        std::slice::from_ref(r),
                        &["robots-out", &id],
                    );
                }
                // Viewers reach robots through a station's router only; a station takes
                // nothing from them.
            }
            Node::Router => self.router_rules(&mut rules, &mut policy),
        }
        json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        })
    }
}

impl AccessConfig {
    /// The router's policy, per link: a robot speaks only under its own id and is asked only
    /// its own queryables; stations ask any robot and hear all; viewers only hear; a camera
    /// publishes only under its own id, and robots take camera frames.
    fn router_rules(
        &self,
        rules: &mut Vec<Value>,
        policy: &mut impl FnMut(&str, &[String], &[&str]),
    ) {
        let all = [format!("{PREFIX}/**")];
        let speaks = [
            "put",
            "delete",
            "reply",
            "declare_queryable",
            "liveliness_token",
        ];
        let watches = [
            "declare_subscriber",
            "declare_liveliness_subscriber",
            "liveliness_query",
        ];
        let asks: Vec<&str> = std::iter::once("query").chain(watches).collect();
        rules.push(rule("stations-in", "ingress", &asks, &all));
        rules.push(rule("stations-out", "egress", &speaks, &all));
        policy("stations", &self.stations, &["stations-in", "stations-out"]);
        rules.push(rule("viewers-in", "ingress", &watches, &all));
        rules.push(rule(
            "viewers-out",
            "egress",
            &["put", "delete", "liveliness_token"],
            &all,
        ));
        policy("viewers", &self.viewers, &["viewers-in", "viewers-out"]);
        // Operators ask any robot's e-stop (and hear its answer) and watch; nothing else.
        rules.push(rule(
            "operators-in",
            "ingress",
            &["query"],
            &[format!("{PREFIX}/*/{}", Topic::EStop.suffix())],
        ));
        rules.push(rule("operators-watch", "ingress", &watches, &all));
        rules.push(rule(
            "operators-out",
            "egress",
            &["put", "delete", "reply", "liveliness_token"],
            &all,
        ));
        policy(
            "operators",
            &self.operators,
            &["operators-in", "operators-watch", "operators-out"],
        );
        let frames = [format!("{CAMERA_PREFIX}/**")];
        for r in &self.robots {
            let own = [format!("{PREFIX}/{r}/**")];
            let queryables: Vec<String> = [Topic::Cmd, Topic::Model, Topic::Frame, Topic::EStop]
                .iter()
                .map(|t| format!("{PREFIX}/{r}/{}", t.suffix()))
                .collect();
            let (id_in, id_asked) = (format!("robot-{r}-in"), format!("robot-{r}-asked"));
            let (id_frames_in, id_frames_out) = (
                format!("robot-{r}-frames-in"),
                format!("robot-{r}-frames-out"),
            );
            rules.push(rule(
                &id_in,
                "ingress",
                &[&speaks[..], &watches[..]].concat(),
                &own,
            ));
            // Asked its own queryables (never a wildcard: it names no single cell), and told of
            // a live process holding its id (the duplicate check at start-up).
            rules.push(rule(
                &id_asked,
                "egress",
                &["query", "liveliness_token"],
                &[
                    &queryables[..],
                    &[format!("{PREFIX}/{r}/{}", Topic::Alive.suffix())][..],
                ]
                .concat(),
            ));
            // Told who watches: a recorder's subscription is a wildcard over every cell
            // (`agile/robot/**`), which no rule on the cell's own keys includes, and a publisher
            // that hears of no subscriber sends nothing. Knowing that someone watches is all
            // it learns; what it may say stays its own keys (`robot-<id>-in`).
            rules.push(rule(
                &format!("robot-{r}-watched"),
                "egress",
                &watches,
                &all,
            ));
            rules.push(rule(
                &id_frames_in,
                "ingress",
                &["declare_subscriber"],
                &frames,
            ));
            rules.push(rule(&id_frames_out, "egress", &["put"], &frames));
            policy(
                &format!("robot-{r}"),
                std::slice::from_ref(r),
                &[
                    &id_in,
                    &id_asked,
                    &format!("robot-{r}-watched"),
                    &id_frames_in,
                    &id_frames_out,
                ],
            );
        }
        self.camera_rules(rules, policy);
    }

    /// One rule pair per camera: each publishes only under its own id.
    fn camera_rules(
        &self,
        rules: &mut Vec<Value>,
        policy: &mut impl FnMut(&str, &[String], &[&str]),
    ) {
        for cam in &self.cameras {
            let keys = [format!("{CAMERA_PREFIX}/{cam}/**")];
            let (r_in, r_out) = (format!("camera-{cam}-in"), format!("camera-{cam}-out"));
            rules.push(rule(&r_in, "ingress", &["put"], &keys));
            rules.push(rule(&r_out, "egress", &["declare_subscriber"], &keys));
            policy(
                &format!("camera-{cam}"),
                std::slice::from_ref(cam),
                &[&r_in, &r_out],
            );
        }
    }
}

fn rule(id: &str, flow: &str, messages: &[&str], keys: &[String]) -> Value {
    json!({
        "id": id,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": keys,
    })
}
