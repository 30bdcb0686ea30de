//! The fleet load test: N synthetic cells ([`crate::loadgen`]) and one `agile-station serve`
//! process, all clients of one router over mutual TLS with the generated access policy, as a
//! deployed fleet runs; then the station's recordings read back: messages lost, one-way latency
//! (the recorder's receive time − the cell's publish stamp, one clock), station CPU and memory.

use crate::certs::{self, Role};
use crate::loadgen::{self, Published};
use agile_shared::config::{AccessConfig, RouterSpec, TlsConfig, ZenohConfig, ZenohMode};
use agile_shared::keyexpr::RobotId;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What to run.
#[derive(Debug, Clone)]
pub struct FleetOptions {
    /// Synthetic cells.
    pub cells: usize,
    /// How long they publish.
    pub duration: Duration,
    /// A new folder for certificates, the station's config and its recordings.
    pub dir: PathBuf,
    /// The `agile-station` binary to run as the station.
    pub station_bin: PathBuf,
}

/// What was measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FleetReport {
    /// Cells run.
    pub cells: usize,
    /// Seconds they published.
    pub duration_s: f64,
    /// Messages published, per topic, over all cells.
    pub published: BTreeMap<String, u64>,
    /// Messages in the recordings, per topic.
    pub recorded: BTreeMap<String, u64>,
    /// Published − recorded, over all topics.
    pub lost: u64,
    /// Gaps the recorder counted in the cells' sequence numbers.
    pub recorder_gaps: u64,
    /// Session files written (one per cell expected).
    pub files: usize,
    /// One-way latency of state messages, cell → router → station (ms): p50, p99, max.
    pub state_latency_ms: [f64; 3],
    /// The load generator's ticks that came a period or more late (its own lag, not the
    /// network's).
    pub late_ticks: u64,
    /// The station process's CPU over the run, in cores (1.0 = one core busy).
    pub station_cpu_cores: f64,
    /// The station process's largest resident memory (MiB).
    pub station_rss_mib: f64,
}

/// Why the load test could not run.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// Setting up (certificates, files, processes).
    #[error("{what}: {detail}")]
    Setup {
        /// What was being done.
        what: String,
        /// Why it failed.
        detail: String,
    },
    /// A cell stopped early.
    #[error(transparent)]
    Cell(#[from] loadgen::LoadError),
}

fn setup(what: impl Into<String>) -> impl FnOnce(String) -> FleetError {
    let what = what.into();
    move |detail| FleetError::Setup { what, detail }
}

/// The JPEG a cell sends: a rendered part on the table, at the camera's size.
fn frame_jpeg() -> Result<Vec<u8>, FleetError> {
    use rand::SeedableRng;
    let cat = agile_sim::catalog::did127(agile_sim::catalog::DID127_SEED)
        .map_err(|e| setup("drawing the part catalog")(e.to_string()))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(32);
    let pose = agile_sim::scene::random_pose(&mut rng, None);
    let look = agile_sim::render::Look::randomized(&mut rng);
    let part = cat
        .first()
        .ok_or_else(|| setup("drawing the part catalog")("it is empty".into()))?;
    let f = agile_sim::scene::cell_renderer().render(&part.part, &pose, &look, &mut rng);
    let (w, h) = (f.color.width, f.color.height);
    let (Ok(w), Ok(h)) = (u16::try_from(w), u16::try_from(h)) else {
        return Err(setup("encoding the frame")(format!("{w}x{h} is too large")));
    };
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, 80)
        .encode(&f.color.data, w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| setup("encoding the frame")(e.to_string()))?;
    Ok(out)
}

fn client(port: u16, tls: TlsConfig) -> ZenohConfig {
    ZenohConfig {
        mode: ZenohMode::Client,
        connect: vec![format!("tls/127.0.0.1:{port}")],
        connect_timeout_s: Some(10.0),
        tls: Some(tls),
        ..ZenohConfig::default()
    }
}

fn tls(dir: &Path, name: &str) -> TlsConfig {
    TlsConfig {
        ca: dir.join(certs::CA_CERT),
        cert: dir.join(format!("{name}.pem")),
        key: dir.join(format!("{name}.key")),
        verify_name: true,
    }
}

/// The station process's CPU ticks (user + system) and resident memory (KiB), from /proc.
fn proc_usage(pid: u32) -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) start after the last ')'.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())?;
    Some((ticks, rss))
}

/// A child killed when dropped (the station, if the run fails half-way).
struct Station(Child);

impl Drop for Station {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Runs the load test and reads its recordings back.
pub async fn run(opts: &FleetOptions) -> Result<FleetReport, FleetError> {
    if opts.cells == 0 {
        return Err(setup("--cells")("must be at least 1".into()));
    }
    let certs_dir = opts.dir.join("certs");
    let names: Vec<String> = (0..opts.cells).map(|i| format!("cell-{i:03}")).collect();
    let cert = |role, name: &str| {
        certs::issue(&certs_dir, role, name, &[], 2)
            .map_err(|e| setup(format!("issuing {name}'s certificate"))(e.to_string()))
    };
    certs::init(&certs_dir, "fleet-test-ca").map_err(|e| setup("making the CA")(e.to_string()))?;
    cert(Role::Router, "router")?;
    cert(Role::Station, "station")?;
    for n in &names {
        cert(Role::Robot, n)?;
    }

    // The router, as `agile-station router-config` makes it for this fleet.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| setup("choosing a port")(e.to_string()))?
        .port();
    let spec = RouterSpec {
        listen: vec![format!("tls/127.0.0.1:{port}")],
        tls: tls(&certs_dir, "router"),
        access: AccessConfig {
            stations: vec!["station".into()],
            robots: names.clone(),
            ..AccessConfig::default()
        },
    };
    let router_cfg = zenoh::Config::from_json5(&spec.zenohd_config().to_string())
        .map_err(|e| setup("the router's configuration")(e.to_string()))?;
    let router = zenoh::open(router_cfg)
        .await
        .map_err(|e| setup("starting the router")(e.to_string()))?;

    // The station, a process of its own, recording without the dashboard.
    let rec = opts.dir.join("recordings");
    let st = tls(&certs_dir, "station");
    let station_toml = opts.dir.join("station.toml");
    std::fs::write(
        &station_toml,
        format!(
            "[zenoh]\nmode = \"client\"\nconnect = [\"tls/127.0.0.1:{port}\"]\nconnect_timeout_s = 10\n\
             [zenoh.tls]\nca = \"{}\"\ncert = \"{}\"\nkey = \"{}\"\n\
             [recorder]\ndir = \"{}\"\n[rerun]\nmode = \"off\"\n",
            st.ca.display(),
            st.cert.display(),
            st.key.display(),
            rec.display()
        ),
    )
    .map_err(|e| setup("writing the station's config")(e.to_string()))?;
    let mut station = Station(
        Command::new(&opts.station_bin)
            .args(["serve", "--config"])
            .arg(&station_toml)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| {
                setup(format!("starting {}", opts.station_bin.display()))(e.to_string())
            })?,
    );
    let pid = station.0.id();
    // Joined and subscribed before the first cell appears.
    tokio::time::sleep(Duration::from_secs(3)).await;

    let jpeg = Arc::new(frame_jpeg()?);
    let mut sessions = Vec::new();
    for n in &names {
        let z = crate::serve::zenoh_config(&client(port, tls(&certs_dir, n)))
            .map_err(|e| setup(format!("{n}'s configuration"))(e.to_string()))?;
        sessions.push(
            zenoh::open(z)
                .await
                .map_err(|e| setup(format!("{n} joining the router"))(e.to_string()))?,
        );
    }
    let (ticks0, _) = proc_usage(pid).unwrap_or((0, 0));
    let t0 = Instant::now();
    let mut cells = tokio::task::JoinSet::new();
    for (n, s) in names.iter().zip(&sessions) {
        let robot =
            RobotId::new(n.clone()).map_err(|e| setup(format!("robot id {n}"))(e.to_string()))?;
        cells.spawn(loadgen::run_cell(
            s.clone(),
            robot,
            jpeg.clone(),
            opts.duration,
        ));
    }
    let mut rss_max = 0u64;
    let mut sample = tokio::time::interval(Duration::from_millis(500));
    let mut total = Published::default();
    while !cells.is_empty() {
        tokio::select! {
            done = cells.join_next() => {
                let p = done
                    .ok_or_else(|| setup("the cells")("ended without a result".into()))?
                    .map_err(|e| setup("a cell's task")(e.to_string()))??;
                total.state += p.state;
                total.anchor += p.anchor;
                total.camera += p.camera;
                total.metrics += p.metrics;
                total.late_ticks += p.late_ticks;
            }
            _ = sample.tick() => {
                if let Some((_, rss)) = proc_usage(pid) {
                    rss_max = rss_max.max(rss);
                }
            }
        }
    }
    let elapsed = t0.elapsed().as_secs_f64();
    let (ticks1, rss) = proc_usage(pid).unwrap_or((ticks0, 0));
    rss_max = rss_max.max(rss);
    // The tokens went with the cells; the station closes each session on its own.
    tokio::time::sleep(Duration::from_secs(2)).await;
    for s in sessions {
        let _ = s.close().await;
    }
    // SAFETY: kill(2) on our own child, not yet reaped (we hold its Child), so the pid is its.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGINT);
    }
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        match station.0.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if Instant::now() < end => std::thread::sleep(Duration::from_millis(100)),
            _ => {
                return Err(setup("stopping the station")(
                    "it did not exit in 30 s".into(),
                ))
            }
        }
    }
    let _ = router.close().await;
    let clk_tck = 100.0; // USER_HZ on Linux
    let mut report = read_back(&rec)?;
    report.cells = opts.cells;
    report.duration_s = elapsed;
    report.published = BTreeMap::from([
        ("state".to_string(), total.state),
        ("anchor".to_string(), total.anchor),
        ("camera/color".to_string(), total.camera),
        ("metrics".to_string(), total.metrics),
    ]);
    report.lost = report
        .published
        .iter()
        .map(|(t, n)| n.saturating_sub(report.recorded.get(t).copied().unwrap_or(0)))
        .sum();
    report.late_ticks = total.late_ticks;
    report.station_cpu_cores = (ticks1.saturating_sub(ticks0)) as f64 / clk_tck / elapsed.max(1e-9);
    report.station_rss_mib = rss_max as f64 / 1024.0;
    Ok(report)
}

/// Counts, gaps and state latency from the recordings in `dir`.
fn read_back(dir: &Path) -> Result<FleetReport, FleetError> {
    let mut recorded: BTreeMap<String, u64> = BTreeMap::new();
    let mut lat_ns: Vec<u64> = Vec::new();
    let mut gaps = 0u64;
    let mut files = 0usize;
    let entries = std::fs::read_dir(dir)
        .map_err(|e| setup(format!("reading {}", dir.display()))(e.to_string()))?;
    for e in entries.flatten() {
        let path = e.path();
        if path.extension().is_none_or(|x| x != "mcap") {
            continue;
        }
        files += 1;
        let bytes = std::fs::read(&path)
            .map_err(|e| setup(format!("reading {}", path.display()))(e.to_string()))?;
        let summary = crate::recorder::inspect::inspect(&path)
            .map_err(|e| setup(format!("inspecting {}", path.display()))(e.to_string()))?;
        gaps += summary.gaps.values().sum::<u64>();
        let stream = mcap::MessageStream::new(&bytes)
            .map_err(|e| setup(format!("opening {}", path.display()))(e.to_string()))?;
        for m in stream {
            let m = m.map_err(|e| setup(format!("reading {}", path.display()))(e.to_string()))?;
            let name = m
                .channel
                .topic
                .splitn(4, '/')
                .nth(3)
                .unwrap_or("")
                .to_string();
            if !["state", "anchor", "camera/color", "metrics"].contains(&name.as_str()) {
                continue;
            }
            if name == "state" {
                lat_ns.push(m.log_time.saturating_sub(m.publish_time));
            }
            *recorded.entry(name).or_default() += 1;
        }
    }
    lat_ns.sort_unstable();
    let q = |p: f64| -> f64 {
        if lat_ns.is_empty() {
            return f64::NAN;
        }
        let i = ((lat_ns.len() - 1) as f64 * p).round() as usize;
        lat_ns[i] as f64 / 1e6
    };
    Ok(FleetReport {
        cells: 0,
        duration_s: 0.0,
        published: BTreeMap::new(),
        recorded,
        lost: 0,
        recorder_gaps: gaps,
        files,
        state_latency_ms: [q(0.5), q(0.99), q(1.0)],
        late_ticks: 0,
        station_cpu_cores: 0.0,
        station_rss_mib: 0.0,
    })
}
