//! The controller's RTDE server (TCP 30004): version negotiation, recipes, the output stream at
//! the controller's rate or a divisor of it, input data packages written into the registers,
//! and text messages.

use super::fields::{self, In, Out};
use super::{Shared, Subscriber};
use agile_shared::rtde::{
    split, Recipe, Reply, Request, RtdeError, RtdeType, TextLevel, TextMessage, MAX_PACKAGE,
    NOT_FOUND, PROTOCOL_VERSION,
};
use std::collections::HashMap;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Duration;

#[derive(Clone)]
struct OutputRecipe {
    id: u8,
    fields: Vec<Out>,
    divisor: u64,
}

#[derive(Default)]
struct ConnState {
    negotiated: bool,
    output: Option<OutputRecipe>,
    inputs: HashMap<u8, Recipe>,
    input_fields: HashMap<u8, Vec<In>>,
    next_input_id: u8,
    next_output_id: u8,
    started: bool,
}

struct Conn {
    id: u64,
    shared: Arc<Shared>,
    writer: Mutex<TcpStream>,
    state: Mutex<ConnState>,
}

impl Conn {
    fn send(&self, r: &Reply) -> std::io::Result<()> {
        let mut buf = Vec::new();
        // Replies the server builds always fit a package: recipe answers are bounded by the
        // request they answer, which itself fitted.
        if let Err(e) = r.encode(&mut buf) {
            tracing::error!("rtde: reply not encodable: {e}");
            return Ok(());
        }
        lock(&self.writer).write_all(&buf)
    }

    fn text(&self, level: TextLevel, message: &str) -> std::io::Result<()> {
        self.send(&Reply::Text(TextMessage {
            message: message.to_owned(),
            source: "RTDE".into(),
            level,
        }))
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Serves one RTDE client until it closes, sends what is not RTDE, or the controller stops.
pub(crate) fn serve(stream: TcpStream, shared: Arc<Shared>, id: u64) {
    let peer = stream
        .peer_addr()
        .map_or_else(|_| "?".into(), |a| a.to_string());
    let Ok(writer) = stream.try_clone() else {
        return;
    };
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let conn = Arc::new(Conn {
        id,
        shared,
        writer: Mutex::new(writer),
        state: Mutex::new(ConnState {
            next_input_id: 1,
            next_output_id: 1,
            ..ConnState::default()
        }),
    });
    if let Err(why) = read_loop(stream, &conn) {
        tracing::info!("rtde {peer}: {why}");
    }
    conn.shared.unsubscribe(conn.id);
    conn.shared.release_inputs(conn.id);
}

fn read_loop(mut stream: TcpStream, conn: &Arc<Conn>) -> Result<(), String> {
    let mut buf: Vec<u8> = Vec::with_capacity(4096);
    let mut chunk = [0u8; 4096];
    loop {
        if conn.shared.stop.load(Ordering::Relaxed) {
            return Err("controller stopping".into());
        }
        match stream.read(&mut chunk) {
            Ok(0) => return Err("client closed the connection".into()),
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(e) => return Err(format!("read: {e}")),
        }
        if buf.len() > 2 * MAX_PACKAGE {
            return Err("client sent more than two packages' worth without a whole one".into());
        }
        loop {
            let (kind, payload, used) = match split(&buf) {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(e) => {
                    let _ = conn.text(TextLevel::Error, &e.to_string());
                    return Err(format!("not RTDE: {e}"));
                }
            };
            let req = match Request::decode(kind, payload) {
                Ok(r) => r,
                Err(e) => {
                    let _ = conn.text(TextLevel::Error, &e.to_string());
                    return Err(format!("bad package: {e}"));
                }
            };
            buf.drain(..used);
            handle(conn, req).map_err(|e| format!("write: {e}"))?;
        }
    }
}

fn handle(conn: &Arc<Conn>, req: Request) -> std::io::Result<()> {
    let negotiated = lock(&conn.state).negotiated;
    match req {
        Request::ProtocolVersion(v) => {
            let ok = v == PROTOCOL_VERSION;
            lock(&conn.state).negotiated = ok;
            conn.send(&Reply::ProtocolVersion { accepted: ok })
        }
        Request::ControllerVersion => {
            let [major, minor, bugfix, build] = conn.shared.core().identity.version;
            conn.send(&Reply::ControllerVersion {
                major,
                minor,
                bugfix,
                build,
            })
        }
        _ if !negotiated => conn.text(
            TextLevel::Error,
            "request protocol version 2 first: this controller speaks only RTDE v2",
        ),
        Request::SetupOutputs {
            frequency_hz,
            names,
        } => setup_outputs(conn, frequency_hz, &names),
        Request::SetupInputs { names } => setup_inputs(conn, &names),
        Request::Start => {
            let accepted = {
                let mut st = lock(&conn.state);
                let ok = st.output.is_some() || !st.inputs.is_empty();
                if ok && !st.started {
                    st.started = true;
                    if let Some(out) = st.output.clone() {
                        subscribe(conn, out);
                    }
                }
                ok
            };
            conn.send(&Reply::Start { accepted })
        }
        Request::Pause => {
            lock(&conn.state).started = false;
            conn.shared.unsubscribe(conn.id);
            conn.send(&Reply::Pause { accepted: true })
        }
        Request::Data { recipe, payload } => write_inputs(conn, recipe, &payload),
        Request::Text(t) => {
            tracing::info!("rtde client says ({}): {}", t.source, t.message);
            Ok(())
        }
    }
}

fn setup_outputs(conn: &Conn, frequency_hz: f64, names: &[String]) -> std::io::Result<()> {
    let rate = conn.shared.core().identity.rate_hz;
    let resolved: Vec<Option<(Out, RtdeType)>> =
        names.iter().map(|n| fields::resolve_output(n)).collect();
    let types: Vec<String> = resolved
        .iter()
        .map(|r| r.map_or(NOT_FOUND.to_owned(), |(_, t)| t.name().to_owned()))
        .collect();
    let mut st = lock(&conn.state);
    let valid_freq = frequency_hz.is_finite() && frequency_hz >= 1.0 && frequency_hz <= rate;
    let complete = resolved.iter().all(Option::is_some) && !names.is_empty();
    let id = if st.started || !valid_freq || !complete {
        0
    } else {
        let id = st.next_output_id;
        st.next_output_id = st.next_output_id.wrapping_add(1).max(1);
        st.output = Some(OutputRecipe {
            id,
            fields: resolved.iter().flatten().map(|(o, _)| *o).collect(),
            divisor: (rate / frequency_hz).round().max(1.0) as u64,
        });
        id
    };
    let started = st.started;
    drop(st);
    if !valid_freq {
        conn.text(
            TextLevel::Error,
            &format!("output frequency {frequency_hz} Hz is outside 1..={rate} Hz"),
        )?;
    } else if started {
        conn.text(
            TextLevel::Error,
            "pause the stream before a new output setup",
        )?;
    }
    conn.send(&Reply::SetupOutputs { recipe: id, types })
}

fn setup_inputs(conn: &Conn, names: &[String]) -> std::io::Result<()> {
    let resolved: Vec<Option<(In, RtdeType)>> =
        names.iter().map(|n| fields::resolve_input(n)).collect();
    let in_use = conn.shared.claim_inputs(conn.id, names, &resolved);
    let types: Vec<String> = resolved
        .iter()
        .zip(&in_use)
        .map(|(r, used)| match (r, used) {
            (None, _) => NOT_FOUND.to_owned(),
            (Some(_), true) => agile_shared::rtde::IN_USE.to_owned(),
            (Some((_, t)), false) => t.name().to_owned(),
        })
        .collect();
    let mut st = lock(&conn.state);
    let complete = resolved.iter().all(Option::is_some) && !in_use.contains(&true);
    let id = if !st.started && !names.is_empty() && complete {
        let id = st.next_input_id;
        st.next_input_id = st.next_input_id.wrapping_add(1).max(1);
        // Every type was resolved above; from_answer cannot fail on them.
        if let Ok(recipe) = Recipe::from_answer(id, names, &types) {
            st.inputs.insert(id, recipe);
            st.input_fields
                .insert(id, resolved.iter().flatten().map(|(i, _)| *i).collect());
        }
        id
    } else {
        0
    };
    drop(st);
    conn.send(&Reply::SetupInputs { recipe: id, types })
}

fn write_inputs(conn: &Conn, recipe: u8, payload: &[u8]) -> std::io::Result<()> {
    // The connection's state is let go before the core is locked: the stream thread locks
    // them the other way round.
    let (values, fields) = {
        let st = lock(&conn.state);
        let (Some(r), Some(f)) = (st.inputs.get(&recipe), st.input_fields.get(&recipe)) else {
            drop(st);
            return conn.text(
                TextLevel::Error,
                &RtdeError::UnknownRecipe(recipe).to_string(),
            );
        };
        // Inputs apply whether or not the output stream was started: ur_rtde's I/O interface,
        // which works against real controllers, never sends start.
        let mut values = Vec::with_capacity(f.len());
        if let Err(e) = r.unpack_into(payload, &mut values) {
            drop(st);
            return conn.text(TextLevel::Error, &e.to_string());
        }
        (values, f.clone())
    };
    let mut core = conn.shared.core();
    for (field, v) in fields.into_iter().zip(values) {
        fields::write(&mut core, field, v);
    }
    Ok(())
}

/// Registers the started stream with the clock and starts its writer, which ends when the
/// subscription does (pause, close, the controller stopping).
fn subscribe(conn: &Arc<Conn>, out: OutputRecipe) {
    // A second of packages at 500 Hz before a slow reader starts losing them.
    let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(512);
    let texts = conn.shared.core().text_cursor();
    conn.shared.subscribe(Subscriber {
        conn: conn.id,
        recipe: out.id,
        fields: out.fields,
        divisor: out.divisor,
        texts,
        tx,
    });
    let c = Arc::clone(conn);
    std::thread::spawn(move || {
        for buf in rx {
            if lock(&c.writer).write_all(&buf).is_err() {
                c.shared.unsubscribe(c.id);
                return;
            }
        }
    });
}
