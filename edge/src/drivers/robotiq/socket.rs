//! The URCap's gripper socket (TCP 63352 on the UR controller): `GET VAR` → `VAR value`,
//! `SET VAR value …` → `ack`.

use super::{RobotiqError, Transport};
use agile_shared::robotiq::Var;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// The socket transport.
pub struct SocketTransport {
    host: String,
    port: u16,
    timeout: Duration,
    conn: Option<BufReader<TcpStream>>,
    line: String,
    out: String,
}

/// The longest answer line read (bytes): the URCap's are under 16.
const MAX_LINE: u64 = 256;

/// What one answer line to `GET <var>` says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GetAnswer {
    /// `<VAR> <0..255>`.
    Value(u8),
    /// `<VAR> ?`: not readable now (the URCap's answer during an e-stop).
    NotReadable,
    /// Anything else.
    Bad,
}

/// Reads the URCap's answer `a` (trimmed) to `GET v`: the variable's name, white space, then a
/// byte or `?`.
fn get_answer(v: Var, a: &str) -> GetAnswer {
    let Some(rest) = a.strip_prefix(v.name()) else {
        return GetAnswer::Bad;
    };
    // `POS5` or `POSITION 5` is not an answer about POS.
    if !rest.starts_with(char::is_whitespace) {
        return GetAnswer::Bad;
    }
    let value = rest.trim();
    if value == "?" {
        return GetAnswer::NotReadable;
    }
    match value.parse::<u8>() {
        Ok(x) if value.bytes().all(|b| b.is_ascii_digit()) => GetAnswer::Value(x),
        _ => GetAnswer::Bad,
    }
}

impl SocketTransport {
    /// The URCap socket at `host:port`, each answer awaited at most `timeout`.
    pub fn new(host: impl Into<String>, port: u16, timeout: Duration) -> Self {
        Self {
            host: host.into(),
            port,
            timeout,
            conn: None,
            line: String::new(),
            out: String::new(),
        }
    }

    fn io(&self, source: std::io::Error) -> RobotiqError {
        if matches!(
            source.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ) {
            return RobotiqError::Timeout {
                endpoint: self.endpoint(),
                waited_ms: self.timeout.as_millis() as u64,
            };
        }
        RobotiqError::Io {
            endpoint: self.endpoint(),
            source,
        }
    }

    fn exchange(&mut self, lines: usize) -> Result<Vec<String>, RobotiqError> {
        let out = std::mem::take(&mut self.out);
        let conn = self.conn.as_mut().ok_or(RobotiqError::NotConnected)?;
        let w = conn.get_mut().write_all(out.as_bytes());
        self.out = out;
        w.map_err(|e| self.io(e))?;
        let mut answers = Vec::with_capacity(lines);
        for _ in 0..lines {
            self.line.clear();
            let conn = self.conn.as_mut().ok_or(RobotiqError::NotConnected)?;
            // Bounded: a peer that never sends a newline cannot grow the buffer without end.
            let read = conn.by_ref().take(MAX_LINE).read_line(&mut self.line);
            match read {
                Ok(0) => {
                    return Err(RobotiqError::Io {
                        endpoint: self.endpoint(),
                        source: std::io::ErrorKind::UnexpectedEof.into(),
                    })
                }
                Ok(_) if !self.line.ends_with('\n') && self.line.len() as u64 >= MAX_LINE => {
                    return Err(RobotiqError::BadAnswer {
                        endpoint: self.endpoint(),
                        request: self.out.trim().to_owned(),
                        answer: format!(
                            "{}… (over {MAX_LINE} bytes, no end of line)",
                            &self.line[..16.min(self.line.len())]
                        ),
                    })
                }
                Ok(_) => answers.push(self.line.trim().to_owned()),
                Err(e) => return Err(self.io(e)),
            }
        }
        Ok(answers)
    }
}

impl Transport for SocketTransport {
    fn endpoint(&self) -> String {
        format!("{}:{}", self.host, self.port)
    }

    fn open(&mut self) -> Result<(), RobotiqError> {
        let endpoint = self.endpoint();
        let err = |source| RobotiqError::Io {
            endpoint: endpoint.clone(),
            source,
        };
        let addr = (self.host.as_str(), self.port)
            .to_socket_addrs()
            .map_err(err)?
            .next()
            .ok_or_else(|| err(std::io::ErrorKind::NotFound.into()))?;
        let s = TcpStream::connect_timeout(&addr, self.timeout).map_err(err)?;
        s.set_read_timeout(Some(self.timeout)).map_err(err)?;
        s.set_nodelay(true).map_err(err)?;
        self.conn = Some(BufReader::new(s));
        Ok(())
    }

    fn get(&mut self, vars: &[Var], out: &mut [u8]) -> Result<(), RobotiqError> {
        self.out.clear();
        for v in vars {
            self.out.push_str("GET ");
            self.out.push_str(v.name());
            self.out.push('\n');
        }
        let answers = self.exchange(vars.len())?;
        for ((v, a), slot) in vars.iter().zip(&answers).zip(out.iter_mut()) {
            *slot = match get_answer(*v, a) {
                GetAnswer::Value(x) => x,
                GetAnswer::NotReadable => return Err(RobotiqError::NotReadable { var: v.name() }),
                GetAnswer::Bad => {
                    return Err(RobotiqError::BadAnswer {
                        endpoint: self.endpoint(),
                        request: format!("GET {}", v.name()),
                        answer: a.clone(),
                    })
                }
            };
        }
        Ok(())
    }

    fn set(&mut self, pairs: &[(Var, u8)]) -> Result<(), RobotiqError> {
        self.out.clear();
        self.out.push_str("SET");
        for (v, x) in pairs {
            self.out.push(' ');
            self.out.push_str(v.name());
            self.out.push(' ');
            self.out.push_str(&x.to_string());
        }
        let request = self.out.clone();
        self.out.push('\n');
        let answers = self.exchange(1)?;
        match answers.first().map(String::as_str) {
            Some("ack") => Ok(()),
            other => Err(RobotiqError::BadAnswer {
                endpoint: self.endpoint(),
                request,
                answer: other.unwrap_or_default().to_owned(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use agile_shared::mutate::Mutator;

    const VARS: [Var; 11] = [
        Var::Act,
        Var::Gto,
        Var::Atr,
        Var::Ard,
        Var::Pos,
        Var::Spe,
        Var::For,
        Var::Sta,
        Var::Pre,
        Var::Obj,
        Var::Flt,
    ];

    #[test]
    fn answers_are_read_by_name_value_or_question_mark() {
        assert_eq!(get_answer(Var::Pos, "POS 123"), GetAnswer::Value(123));
        assert_eq!(get_answer(Var::Pos, "POS   7"), GetAnswer::Value(7));
        assert_eq!(get_answer(Var::Obj, "OBJ ?"), GetAnswer::NotReadable);
        for bad in [
            "POS",
            "POS5",
            "POSITION 5",
            "POS 256",
            "POS -1",
            "POS +5",
            "SPE 5",
            "POS 5 6",
            "",
        ] {
            assert_eq!(get_answer(Var::Pos, bad), GetAnswer::Bad, "{bad:?}");
        }
    }

    /// 100,000 mutated answers (issue 31, bad input): no panic, and every value read is one
    /// that the answer, rewritten canonically, reads the same.
    #[test]
    fn mutated_answers_never_panic_and_read_only_well_formed_values() {
        let mut m = Mutator::new(0x5EED_0B07);
        let (mut values, mut refusals) = (0u32, 0u32);
        for i in 0..100_000usize {
            let v = VARS[i % VARS.len()];
            let seed = format!("{} {}", v.name(), (i * 37) % 256);
            let bytes = m.mutate(seed.as_bytes());
            let text = String::from_utf8_lossy(&bytes);
            let a = text.trim();
            match get_answer(v, a) {
                GetAnswer::Value(x) => {
                    values += 1;
                    assert_eq!(
                        get_answer(v, &format!("{} {x}", v.name())),
                        GetAnswer::Value(x)
                    );
                    let digits = a[v.name().len()..].trim();
                    assert_eq!(digits.parse::<u8>(), Ok(x), "{a:?}");
                }
                GetAnswer::NotReadable => assert!(a.ends_with('?'), "{a:?}"),
                GetAnswer::Bad => refusals += 1,
            }
        }
        assert!(
            values > 1_000 && refusals > 10_000,
            "{values} read, {refusals} refused"
        );
    }
}
