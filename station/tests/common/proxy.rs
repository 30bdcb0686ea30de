//! A TCP relay between two loopback Zenoh nodes that a test can cut: a network partition with
//! real sockets (the connection dropped, new ones refused) and no root needed.

use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Relays `127.0.0.1:<listen>` to `127.0.0.1:<to>` until dropped.
pub struct Relay {
    down: Arc<AtomicBool>,
    open: Arc<Mutex<Vec<TcpStream>>>,
    stop: Arc<AtomicBool>,
    /// The port it listens on.
    pub port: u16,
}

fn pump(mut from: TcpStream, mut to: TcpStream) {
    let _ = std::io::copy(&mut from, &mut to);
    let _ = to.shutdown(Shutdown::Both);
    let _ = from.shutdown(Shutdown::Both);
}

impl Relay {
    /// Starts relaying from `listen` to `to`.
    pub fn start(listen: u16, to: u16) -> Relay {
        let l = TcpListener::bind(("127.0.0.1", listen)).unwrap();
        l.set_nonblocking(true).unwrap();
        let (down, open, stop) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(Mutex::new(Vec::<TcpStream>::new())),
            Arc::new(AtomicBool::new(false)),
        );
        {
            let (down, open, stop) = (down.clone(), open.clone(), stop.clone());
            std::thread::spawn(move || {
                let target = SocketAddr::from(([127, 0, 0, 1], to));
                while !stop.load(Ordering::Relaxed) {
                    match l.accept() {
                        Ok((c, _)) => {
                            if down.load(Ordering::Relaxed) {
                                drop(c); // partitioned: refused
                                continue;
                            }
                            c.set_nonblocking(false).unwrap();
                            let Ok(s) = TcpStream::connect_timeout(&target, Duration::from_secs(1))
                            else {
                                continue;
                            };
                            let mut o = open.lock().unwrap();
                            o.push(c.try_clone().unwrap());
                            o.push(s.try_clone().unwrap());
                            let (c2, s2) = (c.try_clone().unwrap(), s.try_clone().unwrap());
                            std::thread::spawn(move || pump(c, s));
                            std::thread::spawn(move || pump(s2, c2));
                        }
                        Err(_) => std::thread::sleep(Duration::from_millis(20)),
                    }
                }
            });
        }
        Relay {
            down,
            open,
            stop,
            port: listen,
        }
    }

    /// Cuts every relayed connection and refuses new ones until [`Relay::heal`].
    pub fn cut(&self) {
        self.down.store(true, Ordering::Relaxed);
        for s in self.open.lock().unwrap().drain(..) {
            let _ = s.shutdown(Shutdown::Both);
        }
    }

    /// Accepts connections again.
    pub fn heal(&self) {
        self.down.store(false, Ordering::Relaxed);
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.cut();
    }
}
