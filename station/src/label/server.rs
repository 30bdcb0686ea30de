//! The labeling page over HTTP, bound to 127.0.0.1 only: `GET /` the page, `GET /api/shots` the
//! images and labels, `GET /img/<file>` an image of the folder (nothing else of the disk),
//! `POST /api/label` `{file, face, anchor_px}` and `POST /api/clear` `{file}`, each answered with
//! the saved state or `400 {"error": …}` naming what is wrong.

use super::{Label, LabelError, LabelSet};
use serde::Deserialize;
use std::io::Read;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The page: one file, no external scripts or fonts (the cell has no internet).
const PAGE: &str = include_str!("page.html");
/// Bodies of label requests are a few dozen bytes; anything far larger is not ours.
const MAX_BODY: usize = 64 * 1024;

/// Why the server could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The port could not be bound.
    #[error("binding 127.0.0.1:{port}: {detail} (is another labeling page running? try --port 0)")]
    Bind {
        /// Port asked for.
        port: u16,
        /// Why.
        detail: String,
    },
    /// Receiving a request failed.
    #[error("receiving a request: {0}")]
    Io(#[from] std::io::Error),
}

/// An answer: status, content type, body.
#[derive(Debug)]
pub struct Reply {
    /// HTTP status.
    pub status: u16,
    /// `Content-Type`.
    pub content_type: &'static str,
    /// Body.
    pub body: Vec<u8>,
}

impl Reply {
    fn json(status: u16, v: &serde_json::Value) -> Self {
        Self {
            status,
            content_type: "application/json",
            body: v.to_string().into_bytes(),
        }
    }

    fn error(status: u16, what: impl std::fmt::Display) -> Self {
        Self::json(status, &serde_json::json!({ "error": what.to_string() }))
    }
}

/// The labeling page's HTTP server over one [`LabelSet`].
pub struct LabelServer {
    server: tiny_http::Server,
    addr: SocketAddr,
    set: LabelSet,
}

impl LabelServer {
    /// Binds 127.0.0.1:`port` (0: any free port).
    pub fn bind(set: LabelSet, port: u16) -> Result<Self, ServerError> {
        let bind_err = |detail: String| ServerError::Bind { port, detail };
        let server =
            tiny_http::Server::http(("127.0.0.1", port)).map_err(|e| bind_err(e.to_string()))?;
        let addr = server
            .server_addr()
            .to_ip()
            .ok_or_else(|| bind_err("not an IP listener".into()))?;
        Ok(Self { server, addr, set })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Answers requests until `stop` is set (checked every 200 ms).
    pub fn run(&mut self, stop: &AtomicBool) -> Result<(), ServerError> {
        while !stop.load(Ordering::Relaxed) {
            let Some(mut req) = self.server.recv_timeout(Duration::from_millis(200))? else {
                continue;
            };
            let mut body = Vec::new();
            let read = req
                .as_reader()
                .take(MAX_BODY as u64 + 1)
                .read_to_end(&mut body);
            let method = req.method().as_str().to_string();
            let url = req.url().to_string();
            let reply = match read {
                Err(e) => Reply::error(400, format!("reading the request body: {e}")),
                Ok(_) if body.len() > MAX_BODY => Reply::error(413, "request body over 64 KiB"),
                Ok(_) => route(&mut self.set, &method, &url, &body),
            };
            if reply.status >= 400 {
                tracing::warn!("{method} {url}: {}", String::from_utf8_lossy(&reply.body));
            }
            let mut resp =
                tiny_http::Response::from_data(reply.body).with_status_code(reply.status);
            if let Ok(h) = tiny_http::Header::from_bytes("Content-Type", reply.content_type) {
                resp = resp.with_header(h);
            }
            if let Err(e) = req.respond(resp) {
                tracing::warn!("answering {method} {url}: {e}");
            }
        }
        Ok(())
    }
}

#[derive(Deserialize)]
struct FileBody {
    file: String,
}

#[derive(Deserialize)]
struct LabelBody {
    file: String,
    #[serde(flatten)]
    label: Label,
}

/// Answers one request against the set.
pub fn route(set: &mut LabelSet, method: &str, url: &str, body: &[u8]) -> Reply {
    let path = url.split('?').next().unwrap_or(url);
    match (method, path) {
        ("GET", "/") | ("GET", "/index.html") => Reply {
            status: 200,
            content_type: "text/html; charset=utf-8",
            body: PAGE.as_bytes().to_vec(),
        },
        ("GET", "/api/shots") => state(set),
        // Browsers ask for it unprompted; there is none.
        ("GET", "/favicon.ico") => Reply {
            status: 204,
            content_type: "image/x-icon",
            body: Vec::new(),
        },
        ("GET", p) if p.starts_with("/img/") => image(set, &p["/img/".len()..]),
        ("GET", p) if p.starts_with("/api/proposal/") => {
            let name = percent_decode(&p["/api/proposal/".len()..]);
            match set.proposal(&name) {
                Ok(Some(prop)) => Reply::json(200, &serde_json::json!(prop)),
                Ok(None) => Reply::error(
                    404,
                    "no model proposes labels: start the page with `--model X.onnx`",
                ),
                Err(e @ LabelError::UnknownImage(_)) => Reply::error(404, e),
                Err(e) => Reply::error(500, e),
            }
        }
        ("POST", "/api/label") => match serde_json::from_slice::<LabelBody>(body) {
            Err(e) => Reply::error(400, format!("expected {{file, face, anchor_px}}: {e}")),
            Ok(b) => match set.set(&b.file, b.label) {
                Ok(()) => state(set),
                Err(e) => Reply::error(400, e),
            },
        },
        ("POST", "/api/clear") => match serde_json::from_slice::<FileBody>(body) {
            Err(e) => Reply::error(400, format!("expected {{file}}: {e}")),
            Ok(b) => match set.clear(&b.file) {
                Ok(()) => state(set),
                Err(e) => Reply::error(400, e),
            },
        },
        (_, "/" | "/api/shots" | "/api/label" | "/api/clear") => {
            Reply::error(405, format!("{method} is not answered on {path}"))
        }
        _ => Reply::error(404, format!("nothing at {path}")),
    }
}

fn state(set: &LabelSet) -> Reply {
    Reply::json(
        200,
        &serde_json::json!({
            "dir": set.dir().display().to_string(),
            "labels_file": super::LABELS_FILE,
            "labeled": set.labeled(),
            "refused": set.refused(),
            "proposes": set.proposes(),
            "shots": set.entries(),
        }),
    )
}

fn image(set: &LabelSet, name: &str) -> Reply {
    let name = percent_decode(name);
    // Only a name the folder's image list holds is opened: no `..`, no absolute paths.
    let Some(path) = set.image_path(&name) else {
        return Reply::error(404, format!("no image `{name}` in this folder"));
    };
    match std::fs::read(&path) {
        Ok(bytes) => Reply {
            status: 200,
            content_type: "image/png",
            body: bytes,
        },
        Err(e) => Reply::error(500, format!("reading {}: {e}", path.display())),
    }
}

/// `%XX` escapes of a URL path segment (file names with spaces); anything malformed is kept as is.
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16).map(|d| d as u8);
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push(h * 16 + l);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::percent_decode;

    #[test]
    fn percent_decoding_keeps_malformed_escapes() {
        assert_eq!(percent_decode("shot%200.png"), "shot 0.png");
        assert_eq!(percent_decode("a%2"), "a%2");
        assert_eq!(percent_decode("%zz"), "%zz");
        assert_eq!(percent_decode("..%2F..%2Fetc"), "../../etc");
    }
}
