//! Config files: the shipped ones load, bad ones name the key and the file.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::config::{ConfigError, EdgeConfig, FrontAnchor, RimAnchor, StationConfig};
use std::path::{Path, PathBuf};

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(p)
}

#[test]
fn shipped_configs_load() {
    let e = EdgeConfig::load(&repo("configs/edge.toml")).unwrap();
    assert_eq!(e.control.rate_hz, 50.0);
    assert_eq!(e.perception.rate_hz, 10.0);
    assert_eq!(e.perception.sync_eps_ms, 10.0);
    assert!(!e.zenoh.multicast_scouting);
    assert_eq!(e.perception.rim_anchor, RimAnchor::Outline);
    assert_eq!(e.perception.face_views, 4);
    assert!(e.perception.outline_colour);
    assert_eq!(e.perception.front_anchor, FrontAnchor::Centroid);
    assert_eq!(e.task.place_tolerance_m, 0.008);
    let s = StationConfig::load(&repo("configs/station.toml")).unwrap();
    assert_eq!(s.recorder.flush_ms, 1000);
}

#[test]
fn empty_file_gives_defaults() {
    let e = EdgeConfig::parse("", Path::new("mem.toml")).unwrap();
    assert_eq!(e, EdgeConfig::default());
    let s = StationConfig::parse("", Path::new("mem.toml")).unwrap();
    assert_eq!(s, StationConfig::default());
}

fn edge_err(text: &str) -> String {
    let err = EdgeConfig::parse(text, Path::new("configs/bad-edge.toml")).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("configs/bad-edge.toml"),
        "file not named: {msg}"
    );
    msg
}

#[test]
fn unknown_keys_are_errors_naming_the_key() {
    let msg = edge_err("[control]\nrate_hz = 50\nrat_hz = 10\n");
    assert!(msg.contains("rat_hz"), "{msg}");
    let msg = edge_err("[contrl]\n");
    assert!(msg.contains("contrl"), "{msg}");
}

#[test]
fn the_rim_anchor_source_is_one_of_three_names() {
    let e = EdgeConfig::parse(
        "[perception]\nrim_anchor = \"model\"\n",
        Path::new("m.toml"),
    )
    .unwrap();
    assert_eq!(e.perception.rim_anchor, RimAnchor::Model);
    let msg = edge_err("[perception]\nrim_anchor = \"corner\"\n");
    assert!(msg.contains("corner") && msg.contains("outline"), "{msg}");
}

#[test]
fn the_front_anchor_source_is_the_centroid_unless_the_model_is_named() {
    assert_eq!(
        EdgeConfig::default().perception.front_anchor,
        FrontAnchor::Centroid
    );
    let e = EdgeConfig::parse(
        "[perception]\nfront_anchor = \"model\"\n",
        Path::new("m.toml"),
    )
    .unwrap();
    assert_eq!(e.perception.front_anchor, FrontAnchor::Model);
    let msg = edge_err("[perception]\nfront_anchor = \"pixel\"\n");
    assert!(msg.contains("pixel") && msg.contains("centroid"), "{msg}");
}

#[test]
fn the_outline_from_colour_is_on_unless_turned_off_and_takes_only_a_bool() {
    assert!(EdgeConfig::default().perception.outline_colour);
    let e = EdgeConfig::parse(
        "[perception]\noutline_colour = false\n",
        Path::new("m.toml"),
    )
    .unwrap();
    assert!(!e.perception.outline_colour);
    let msg = edge_err("[perception]\noutline_colour = \"depth\"\n");
    assert!(
        msg.contains("outline_colour") || msg.contains("bool"),
        "{msg}"
    );
}

#[test]
fn out_of_range_values_name_key_and_value() {
    let cases = [
        (
            "[control]\nrate_hz = 0.0\n",
            "control.rate_hz must be in 1..=500 (got 0)",
        ),
        (
            "[control]\nrate_hz = 600.0\n",
            "control.rate_hz must be in 1..=500 (got 600)",
        ),
        (
            "[control]\nservo_gain = 50.0\n",
            "control.servo_gain must be in 100..=2000 (got 50)",
        ),
        (
            "[perception]\nface_views = 0\n",
            "perception.face_views must be in 1..=4 (got 0)",
        ),
        (
            "[perception]\nface_views = 5\n",
            "perception.face_views must be in 1..=4 (got 5)",
        ),
        (
            "[perception]\nsync_eps_ms = 0.0\n",
            "perception.sync_eps_ms",
        ),
        (
            "[perception]\nrate_hz = 60.0\n[control]\nrate_hz = 20.0\n",
            "perception.rate_hz must not exceed",
        ),
        ("robot_id = \"a/b\"\n", "robot_id"),
        (
            "[safety]\nworkspace_min_m = [1.0, 0.0, 0.0]\nworkspace_max_m = [0.5, 1.0, 1.0]\n",
            "safety.workspace_min_m[0]",
        ),
        (
            "[zenoh]\nconnect = [\"127.0.0.1:7447\"]\n",
            "zenoh.connect[0]",
        ),
        (
            "[zenoh]\nmode = \"client\"\n",
            "zenoh.connect must name at least one router",
        ),
        (
            "[telemetry]\nstate_decimation = 0\n",
            "telemetry.state_decimation must be in 1..=500 (got 0)",
        ),
    ];
    for (text, want) in cases {
        let msg = edge_err(text);
        assert!(msg.contains(want), "{text:?}: {msg}");
    }
}

#[test]
fn wrong_types_are_parse_errors() {
    let err =
        EdgeConfig::parse("[control]\nrate_hz = \"fast\"\n", Path::new("x.toml")).unwrap_err();
    assert!(matches!(err, ConfigError::Parse { .. }));
    assert!(err.to_string().contains("rate_hz"), "{err}");
}

#[test]
fn station_values_are_checked() {
    let err = StationConfig::parse("[recorder]\nflush_ms = 1\n", Path::new("s.toml")).unwrap_err();
    assert!(err.to_string().contains("recorder.flush_ms"), "{err}");
    let err = StationConfig::parse(
        "[rerun]\nmode = \"grpc\"\ngrpc_url = \"http://x\"\n",
        Path::new("s.toml"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("rerun.grpc_url"), "{err}");
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let err = EdgeConfig::load(Path::new("/nonexistent/edge.toml")).unwrap_err();
    assert!(matches!(err, ConfigError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/edge.toml"));
}

#[test]
fn primitive_and_task_values_are_checked_naming_the_key() {
    let cases = [
        (
            "[primitives]\ngrip_force_n = 500.0\n",
            "primitives.grip_force_n",
        ),
        (
            "[primitives]\npre_tilt_deg = -5.0\n",
            "primitives.pre_tilt_deg",
        ),
        ("[task]\ngoal_xy_m = [0.45, 7.0]\n", "task.goal_xy_m[1]"),
        ("[task]\nmax_primitives = 0\n", "task.max_primitives"),
        (
            "[perception]\nvirtual_latency_ms = -1.0\n",
            "perception.virtual_latency_ms",
        ),
    ];
    for (text, key) in cases {
        let msg = edge_err(text);
        assert!(msg.contains(key), "{text}: {msg}");
    }
}

#[test]
fn a_spin_that_would_take_half_a_core_is_refused() {
    let msg = edge_err("[control]\nspin_us = 6000.0\n");
    assert!(msg.contains("control.spin_us"), "{msg}");
    let msg = edge_err("[control]\nrate_hz = 500.0\nspin_us = 1500.0\n");
    assert!(
        msg.contains("control.spin_us") && msg.contains("half a core"),
        "{msg}"
    );
}

#[test]
fn the_recheck_is_on_unless_turned_off_and_takes_only_a_bool() {
    assert!(EdgeConfig::default().task.recheck);
    let e = EdgeConfig::parse("[task]\nrecheck = false\n", Path::new("r.toml")).unwrap();
    assert!(!e.task.recheck);
    let msg = edge_err("[task]\nrecheck = \"maybe\"\n");
    assert!(msg.contains("recheck") && msg.contains("boolean"), "{msg}");
}

fn set(s: &str) -> agile_shared::config::Override {
    s.parse().unwrap()
}

#[test]
fn overrides_set_values_that_are_validated_like_the_file() {
    let shipped = repo("configs/edge.toml");
    let e = EdgeConfig::load_with(
        &shipped,
        &[
            set("perception.face_views=1"),
            set("perception.rim_anchor=model"),
            set("task.recheck=false"),
            set("perception.virtual_latency_ms = 100"),
            set("task.goal_xy_m=[0.40, 0.05]"),
        ],
    )
    .unwrap();
    assert_eq!(e.perception.face_views, 1);
    assert_eq!(e.perception.rim_anchor, RimAnchor::Model);
    assert!(!e.task.recheck);
    assert_eq!(e.perception.virtual_latency_ms, Some(100.0));
    assert_eq!(e.task.goal_xy_m, [0.40, 0.05]);
    // Everything else as in the file.
    assert_eq!(e.control.rate_hz, 50.0);

    let err = EdgeConfig::load_with(&shipped, &[set("control.rate_hz=5000")])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("control.rate_hz") && err.contains("5000"),
        "{err}"
    );
    let err = EdgeConfig::load_with(&shipped, &[set("perception.face_veiws=1")])
        .unwrap_err()
        .to_string();
    assert!(err.contains("face_veiws"), "{err}");
    let err = EdgeConfig::load_with(&shipped, &[set("task.recheck=maybe")])
        .unwrap_err()
        .to_string();
    assert!(err.contains("recheck"), "{err}");
    let err = EdgeConfig::load_with(&shipped, &[set("robot_id.x=1")])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`robot_id` is a value, not a section"),
        "{err}"
    );
}

#[test]
fn an_override_is_key_equals_value() {
    let e = "perception.face_views".parse::<agile_shared::config::Override>();
    assert!(e.unwrap_err().to_string().contains("expected KEY=VALUE"));
    let e = "perception..face_views=1".parse::<agile_shared::config::Override>();
    assert!(e.unwrap_err().to_string().contains("empty part"));
    let o = set("perception.model=models/x.onnx");
    assert_eq!(o.value, toml::Value::String("models/x.onnx".into()));
    assert_eq!(set("a.b=2").value, toml::Value::Integer(2));
}

const SECURED: &str = "robot_id = \"cell-1\"\n[zenoh]\nlisten = [\"tls/0.0.0.0:7450\"]\n\
    [zenoh.tls]\nca = \"certs/ca.pem\"\ncert = \"certs/cell-1.pem\"\nkey = \"certs/cell-1.key\"\n\
    [zenoh.access]\nstations = [\"station\"]\ncameras = [\"d435-1\"]\n";

#[test]
fn access_control_needs_tls_and_certificate_names() {
    let msg = edge_err("[zenoh.access]\nstations = [\"station\"]\n");
    assert!(
        msg.contains("zenoh.access") && msg.contains("needs [zenoh.tls]"),
        "{msg}"
    );
    let bad = SECURED.replace("[\"station\"]", "[\"station one\"]");
    let msg = edge_err(&bad);
    assert!(msg.contains("zenoh.access.stations[0]"), "{msg}");
    let msg = edge_err(&SECURED.replace("ca = ", "cafile = "));
    assert!(msg.contains("cafile"), "{msg}");
}

#[test]
fn a_robot_lets_stations_query_only_its_own_queryables() {
    use agile_shared::config::Node;
    let e = EdgeConfig::parse(SECURED, Path::new("mem.toml")).unwrap();
    let robot = e.robot().unwrap();
    let entries = e.zenoh.json5_entries(Node::Robot(&robot));
    let get = |k: &str| {
        entries
            .iter()
            .find(|(key, _)| *key == k)
            .map(|(_, v)| v.clone())
            .unwrap_or_else(|| panic!("no {k}"))
    };
    assert_eq!(get("transport/link/tls/enable_mtls"), "true");
    assert_eq!(
        get("transport/link/tls/connect_certificate"),
        "\"certs/cell-1.pem\""
    );
    let acl: serde_json::Value = serde_json::from_str(&get("access_control")).unwrap();
    assert_eq!(acl["default_permission"], "deny");
    let rule = |id: &str| {
        acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == id)
            .unwrap_or_else(|| panic!("no rule {id}"))
            .clone()
    };
    let cmd = rule("commands-in");
    assert_eq!(cmd["flows"], serde_json::json!(["ingress"]));
    assert_eq!(
        cmd["key_exprs"],
        serde_json::json!([
            "agile/robot/cell-1/cmd",
            "agile/robot/cell-1/model",
            "agile/robot/cell-1/frame",
            "agile/robot/cell-1/estop"
        ])
    );
    // Operators get the e-stop alone.
    assert_eq!(
        rule("estop-in")["key_exprs"],
        serde_json::json!(["agile/robot/cell-1/estop"])
    );
    assert_eq!(
        rule("telemetry-out")["key_exprs"],
        serde_json::json!(["agile/robot/cell-1/**"])
    );
    assert_eq!(
        rule("camera-d435-1-in")["key_exprs"],
        serde_json::json!(["agile/camera/d435-1/**"])
    );
    let subjects = acl["subjects"].as_array().unwrap();
    assert!(
        subjects
            .iter()
            .any(|s| s["id"] == "stations"
                && s["cert_common_names"] == serde_json::json!(["station"]))
    );
    // No viewers named: no viewers' subject, so no such identity is let in.
    assert!(!subjects.iter().any(|s| s["id"] == "viewers"));
}

#[test]
fn plain_tcp_beyond_loopback_is_warned_about() {
    let e = EdgeConfig::parse(
        "[zenoh]\nlisten = [\"tcp/0.0.0.0:7450\", \"tcp/127.0.0.1:7451\", \"tcp/[::1]:7452\", \"tls/0.0.0.0:7453\"]\n",
        Path::new("mem.toml"),
    )
    .unwrap();
    let w = e.zenoh.warnings();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("tcp/0.0.0.0:7450"), "{w:?}");
}

#[test]
fn a_missing_empty_or_folder_tls_file_is_named_before_zenoh_starts() {
    let dir = std::env::temp_dir().join(format!("agile-tlsfiles-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("key-as-folder")).unwrap();
    std::fs::write(dir.join("ca.pem"), "-----BEGIN CERTIFICATE-----\nMIIB\n").unwrap();
    std::fs::write(dir.join("node.pem"), "").unwrap();
    let tls = |cert: &str, key: &str| agile_shared::config::TlsConfig {
        ca: dir.join("ca.pem"),
        cert: dir.join(cert),
        key: dir.join(key),
        verify_name: true,
    };
    let e = tls("absent.pem", "key-as-folder")
        .check_files()
        .unwrap_err();
    assert_eq!(e.what, "cert");
    assert_eq!(e.source.kind(), std::io::ErrorKind::NotFound);
    assert!(e.to_string().contains("absent.pem"), "{e}");
    assert!(e.to_string().contains("mount the cell's keys"), "{e}");
    std::fs::write(dir.join("good.pem"), "-----BEGIN CERTIFICATE-----\n").unwrap();
    let e = tls("good.pem", "key-as-folder").check_files().unwrap_err();
    assert_eq!(e.what, "key");
    assert!(e.to_string().contains("key-as-folder"), "{e}");
    let e = tls("node.pem", "good.pem").check_files().unwrap_err();
    assert_eq!(
        (e.what, e.source.kind()),
        ("cert", std::io::ErrorKind::InvalidData)
    );
    tls("good.pem", "good.pem").check_files().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn connect_timeout_reaches_zenoh_in_milliseconds_and_is_range_checked() {
    use agile_shared::config::Node;
    let e = StationConfig::parse(
        "[zenoh]\nmode = \"client\"\nconnect = [\"tls/router:7447\"]\nconnect_timeout_s = 30\n",
        Path::new("mem.toml"),
    )
    .unwrap();
    let entries = e.zenoh.json5_entries(Node::Station);
    assert!(entries.contains(&("connect/timeout_ms", "30000".to_string())));
    // Absent: Zenoh's own default stays.
    let d = StationConfig::parse("", Path::new("mem.toml")).unwrap();
    assert!(!d
        .zenoh
        .json5_entries(Node::Station)
        .iter()
        .any(|(k, _)| *k == "connect/timeout_ms"));
    let err = StationConfig::parse("[zenoh]\nconnect_timeout_s = -1\n", Path::new("mem.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("zenoh.connect_timeout_s"), "{err}");
}

#[test]
fn the_container_stack_configs_load_as_clients_of_the_router_over_tls() {
    let e = EdgeConfig::load(&repo("docker/config/edge.toml")).unwrap();
    assert_eq!(e.zenoh.mode, agile_shared::config::ZenohMode::Client);
    assert_eq!(e.zenoh.connect, ["tls/router:7447"]);
    assert!(e.zenoh.tls.is_some());
    assert!(e.zenoh.warnings().is_empty(), "{:?}", e.zenoh.warnings());
    let s = StationConfig::load(&repo("docker/config/station.toml")).unwrap();
    assert_eq!(s.zenoh.connect, ["tls/router:7447"]);
    assert!(s.zenoh.tls.is_some());
    assert!(s.recorder.dir.starts_with("/var/lib/agile"));
}

#[test]
fn the_jetson_cell_config_asks_for_tensorrt_with_an_engine_cache() {
    let e = EdgeConfig::load(&repo("docker/config/edge-l4t.toml")).unwrap();
    assert_eq!(
        e.perception.execution_provider,
        agile_shared::config::ExecutionProvider::Tensorrt
    );
    assert_eq!(
        e.perception.tensorrt_cache_dir.as_deref(),
        Some(Path::new("/var/cache/agile/trt"))
    );
    assert_eq!(e.backend.kind, agile_shared::config::BackendKind::Real);
}

#[test]
fn a_router_without_a_station_or_with_a_plain_endpoint_is_refused_by_name() {
    use agile_shared::config::{AccessConfig, RouterSpec, TlsConfig};
    let spec = |stations: Vec<String>, listen: &str| RouterSpec {
        listen: vec![listen.into()],
        tls: TlsConfig {
            ca: "ca.pem".into(),
            cert: "node.pem".into(),
            key: "node.key".into(),
            verify_name: true,
        },
        access: AccessConfig {
            stations,
            robots: vec!["cell-1".into()],
            ..AccessConfig::default()
        },
    };
    let e = spec(vec![], "tls/[::]:7447").validate().unwrap_err();
    assert_eq!(e.key, "router.stations");
    let e = spec(vec!["station".into()], "tcp/[::]:7447")
        .validate()
        .unwrap_err();
    assert_eq!(e.key, "router.listen[0]");
    let e = spec(vec!["a b".into()], "tls/[::]:7447")
        .validate()
        .unwrap_err();
    assert_eq!(e.key, "router.stations[0]");
    let ok = spec(vec!["station".into()], "tls/[::]:7447");
    ok.validate().unwrap();
    let z = ok.zenohd_config();
    assert_eq!(z["mode"], "router");
    assert_eq!(z["access_control"]["default_permission"], "deny");
    assert_eq!(z["transport"]["link"]["tls"]["enable_mtls"], true);
    // A cell is asked only its own queryables and its token; never a wildcard.
    let rules = z["access_control"]["rules"].as_array().unwrap();
    let asked = rules
        .iter()
        .find(|r| r["id"] == "robot-cell-1-asked")
        .unwrap();
    assert_eq!(
        asked["key_exprs"],
        serde_json::json!([
            "agile/robot/cell-1/cmd",
            "agile/robot/cell-1/model",
            "agile/robot/cell-1/frame",
            "agile/robot/cell-1/estop",
            "agile/robot/cell-1/alive"
        ])
    );
}

#[test]
fn guarded_contact_settings_are_checked_against_each_other() {
    let e = EdgeConfig::load(&repo("configs/edge.toml")).unwrap();
    assert!(e.primitives.guard_contact);
    assert_eq!(e.primitives.contact_force_n, 10.0);
    assert_eq!(e.primitives.table_z_m, 0.0);
    // A search faster than the descent it ends is no search.
    let msg = edge_err("[primitives]\ncontact_speed_m_s = 0.02\nsearch_speed_m_s = 0.03\n");
    assert!(msg.contains("primitives.search_speed_m_s"), "{msg}");
    let msg = edge_err("[primitives]\ncontact_force_n = 500.0\n");
    assert!(msg.contains("primitives.contact_force_n"), "{msg}");
    let msg = edge_err("[primitives]\ntable_z_m = 0.5\n");
    assert!(msg.contains("primitives.table_z_m"), "{msg}");
}

#[test]
fn part_files_are_for_the_simulated_cell_and_each_entry_names_something() {
    let e = EdgeConfig::parse(
        "[backend]\nparts = [\"configs/parts/*.toml\", \"my/t-plate.toml\"]\n",
        Path::new("mem.toml"),
    )
    .unwrap();
    assert_eq!(e.backend.parts, ["configs/parts/*.toml", "my/t-plate.toml"]);
    let msg = edge_err("[backend]\nparts = [\"a.toml\", \" \"]\n");
    assert!(
        msg.contains("backend.parts") && msg.contains("entry 1 is empty"),
        "{msg}"
    );
    let msg = edge_err("[backend]\nkind = \"real\"\nparts = [\"a.toml\"]\n");
    assert!(
        msg.contains("backend.parts") && msg.contains("real cell"),
        "{msg}"
    );
    let msg = edge_err("[backend]\nparts = \"a.toml\"\n");
    assert!(msg.contains("parts"), "{msg}");
    // The simulated camera's clock offset is the sim backend's, and checked there.
    let msg = edge_err("[backend]\nsim_camera_clock_offset_ms = 5000\n");
    assert!(msg.contains("backend.sim_camera_clock_offset_ms"), "{msg}");
}
