//! A minimal Foxglove WebSocket client (v1, `foxglove.sdk.v1`): connects, subscribes to
//! every advertised channel and counts what it receives, on a thread of its own. It is the
//! connected viewer of `hfpc bench viewer` (a real client over TCP, so the server encodes and
//! sends everything a Foxglove app would get).

use super::ViewError;
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

/// The WebSocket subprotocol: the v1 Foxglove protocol (formerly `foxglove.websocket.v1`), as
/// the Foxglove SDK 0.30 names it.
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// What a client received.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ClientCounts {
    /// Channels subscribed.
    pub channels: u64,
    /// Binary message-data frames received.
    pub messages: u64,
    /// Their bytes.
    pub bytes: u64,
}

/// A connected client; [`Client::close`] ends it.
#[derive(Debug)]
pub struct Client {
    stop: Arc<AtomicBool>,
    messages: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<ClientCounts, ViewError>>>,
}

fn err(e: impl std::fmt::Display) -> ViewError {
    ViewError::Server {
        message: format!("client: {e}"),
    }
}

impl Client {
    /// Connect to `127.0.0.1:port` and subscribe to every channel the server advertises.
    pub fn connect(port: u16) -> Result<Client, ViewError> {
        let stream = TcpStream::connect(("127.0.0.1", port)).map_err(err)?;
        stream
            .set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(err)?;
        let mut req = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .map_err(err)?;
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().map_err(err)?);
        let (ws, _) = tungstenite::client(req, stream).map_err(err)?;
        let stop = Arc::new(AtomicBool::new(false));
        let messages = Arc::new(AtomicU64::new(0));
        let thread = {
            let stop = stop.clone();
            let messages = messages.clone();
            std::thread::Builder::new()
                .name("hfpc-view-client".into())
                .spawn(move || read_loop(ws, &stop, &messages))
                .map_err(err)?
        };
        Ok(Client {
            stop,
            messages,
            thread: Some(thread),
        })
    }

    /// Binary messages received so far.
    pub fn messages(&self) -> u64 {
        self.messages.load(Ordering::Relaxed)
    }

    /// Disconnect and report.
    pub fn close(mut self) -> Result<ClientCounts, ViewError> {
        self.stop.store(true, Ordering::SeqCst);
        match self.thread.take().map(|h| h.join()) {
            Some(Ok(r)) => r,
            _ => Err(err("the client thread panicked")),
        }
    }
}

impl Drop for Client {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.thread.take() {
            let _ = h.join();
        }
    }
}

fn read_loop(
    mut ws: tungstenite::WebSocket<TcpStream>,
    stop: &AtomicBool,
    messages: &AtomicU64,
) -> Result<ClientCounts, ViewError> {
    let mut counts = ClientCounts::default();
    let mut next_sub = 1_u64;
    while !stop.load(Ordering::SeqCst) {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).map_err(err)?;
                if v["op"] == "advertise" {
                    let subs: Vec<serde_json::Value> = v["channels"]
                        .as_array()
                        .map(|a| a.as_slice())
                        .unwrap_or_default()
                        .iter()
                        .map(|c| {
                            let id = next_sub;
                            next_sub += 1;
                            serde_json::json!({"id": id, "channelId": c["id"]})
                        })
                        .collect();
                    counts.channels += subs.len() as u64;
                    let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    ws.send(Message::text(msg.to_string())).map_err(err)?;
                }
            }
            Ok(Message::Binary(b)) => {
                counts.messages += 1;
                counts.bytes += b.len() as u64;
                messages.fetch_add(1, Ordering::Relaxed);
            }
            Ok(Message::Close(_)) => break,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => break,
            Err(e) => return Err(err(e)),
        }
    }
    let _ = ws.close(None);
    let _ = ws.flush();
    Ok(counts)
}
