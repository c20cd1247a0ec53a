//! The study server: the page (HTML and JavaScript embedded in the binary, no build step) at
//! `/`, the websocket at `/ws`, one [`driver`] thread per connected client.
//! It binds loopback unless told otherwise; bound to every interface (`0.0.0.0` or `::`),
//! its [`Server::url`] is the loopback one, which a browser on the same machine opens.

use crate::db::StudyDb;
use crate::driver::{self, Inbound, Outbound, Shared};
use crate::protocol::{parse_client, ServerMsg, MAX_MESSAGE_BYTES};
use crate::{Study, StudyError};
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::header;
use axum::response::{Html, IntoResponse};
use axum::routing::get;
use axum::Router;
use futures_util::{SinkExt, StreamExt};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::TrySendError;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The page.
pub const INDEX_HTML: &str = include_str!("../assets/index.html");
/// The page's script.
pub const STUDY_JS: &str = include_str!("../assets/study.js");

/// Frames beyond this size close the connection at the transport (the participant resumes
/// on reconnecting); frames between [`MAX_MESSAGE_BYTES`] and this are answered with an
/// error and the session goes on.
const TRANSPORT_LIMIT: usize = 4 * MAX_MESSAGE_BYTES;

/// The messages from a client that may wait for its driver to read them; a client that sends
/// more is dropped (the driver reads a page's few messages per step at once, except while it
/// rebuilds a resumed block, when the page has nothing to send).
const INBOUND_CAPACITY: usize = 4096;

/// A running study server.
pub struct Server {
    addr: SocketAddr,
    shared: Arc<Shared>,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

impl Server {
    /// Binds `host:port` (port 0: any free port), opens the database (a clear error when it
    /// is locked, read-only or made for another study) and starts serving. The address is
    /// bound first, so that a start refused for its address creates no database.
    pub async fn start(db: &Path, host: &str, port: u16, study: Study) -> Result<Self, StudyError> {
        let listener = tokio::net::TcpListener::bind((host, port))
            .await
            .map_err(|e| StudyError::Input(format!("cannot listen on {host}:{port}: {e}")))?;
        let database = StudyDb::open(db, &study.description())?;
        let aborted = database.abort_open_episodes()?;
        if aborted > 0 {
            crate::log_line!("study: {aborted} episode(s) left open by an earlier run marked aborted; they will be played again");
        }
        let shared = Arc::new(Shared::new(study, database));
        let addr = listener
            .local_addr()
            .map_err(|e| StudyError::Io(format!("listening socket: {e}")))?;
        let app = Router::new()
            .route("/", get(|| async { Html(INDEX_HTML) }))
            .route(
                "/study.js",
                get(|| async {
                    (
                        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
                        STUDY_JS,
                    )
                }),
            )
            .route("/ws", get(ws_upgrade))
            .with_state(shared.clone());
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            let served = axum::serve(listener, app)
                .with_graceful_shutdown(async {
                    let _ = rx.await;
                })
                .await;
            if let Err(e) = served {
                crate::log_line!("study: server: {e}");
            }
        });
        Ok(Self {
            addr,
            shared,
            shutdown: Some(tx),
            task,
        })
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's URL, as a browser on this machine opens it ([`page_url`]).
    pub fn url(&self) -> String {
        page_url(self.addr)
    }

    /// Whether the server listens on every interface (bound to `0.0.0.0` or `::`): other
    /// machines reach it at this machine's address.
    pub fn on_all_interfaces(&self) -> bool {
        self.addr.ip().is_unspecified()
    }

    /// Stops accepting, ends every live session (their open episodes are marked aborted)
    /// and closes the database.
    pub async fn stop(mut self) {
        self.shared.stopping.store(true, Ordering::Relaxed);
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        let _ = tokio::time::timeout(Duration::from_secs(5), &mut self.task).await;
        let until = Instant::now() + Duration::from_secs(10);
        while Arc::strong_count(&self.shared) > 1 && Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// Serves until `stop` completes (the command line's Ctrl-C or SIGTERM), then stops as
    /// [`Self::stop`] does, so the database is closed and its write-ahead log folded into the
    /// file either way.
    pub async fn run_until(self, stop: impl std::future::Future<Output = ()>) -> Result<(), StudyError> {
        stop.await;
        crate::log_line!("study: stopping");
        self.stop().await;
        Ok(())
    }
}

/// The page's URL at `addr`, as a browser on this machine opens it: an unspecified address
/// (`0.0.0.0`, `::`, every interface) is not one a browser can open, and the loopback address
/// of its family stands for it.
pub fn page_url(mut addr: SocketAddr) -> String {
    match addr.ip() {
        IpAddr::V4(ip) if ip.is_unspecified() => addr.set_ip(Ipv4Addr::LOCALHOST.into()),
        IpAddr::V6(ip) if ip.is_unspecified() => addr.set_ip(Ipv6Addr::LOCALHOST.into()),
        _ => {}
    }
    format!("http://{addr}/")
}

async fn ws_upgrade(
    ws: WebSocketUpgrade,
    headers: axum::http::HeaderMap,
    State(shared): State<Arc<Shared>>,
) -> axum::response::Response {
    let text = |name| headers.get(name).and_then(|v| v.to_str().ok());
    if let Err(why) = same_site(text(header::HOST), text(header::ORIGIN)) {
        crate::log_line!("study: refused a websocket: {why}");
        return (
            axum::http::StatusCode::FORBIDDEN,
            "refused: open the study's page at its own address",
        )
            .into_response();
    }
    let Some(slot) = ConnectionSlot::take(&shared) else {
        let refused = shared.refused_connections.fetch_add(1, Ordering::Relaxed) + 1;
        // The first refusal and then every power of two: a flood cannot fill the log.
        if refused.is_power_of_two() {
            crate::log_line!(
                "study: told a websocket the server is busy: {} connections are open, the most \
                 --max-connections allows ({refused} turned away so far)",
                shared.study.max_connections
            );
        }
        // A browser cannot read a refused handshake's status (its page would only see a lost
        // connection), so the socket is opened to say why and closed; it takes no slot and no
        // thread.
        return ws
            .max_message_size(TRANSPORT_LIMIT)
            .max_frame_size(TRANSPORT_LIMIT)
            .on_upgrade(busy);
    };
    ws.max_message_size(TRANSPORT_LIMIT)
        .max_frame_size(TRANSPORT_LIMIT)
        .on_upgrade(move |socket| client(socket, shared, Arc::new(slot)))
}

/// What a connection beyond [`Study::max_connections`] is told before its socket closes.
pub const BUSY_MESSAGE: &str = "The study server is serving as many participants as it can right now. \
     Please wait a few minutes, then reload the page and enter the same participant id.";

/// Tells a connection beyond the limit that the server is busy ([`ServerMsg::Busy`]) and closes
/// it with close code 1013 (try again later); a client that does not read is not waited for
/// longer than a second.
async fn busy(mut socket: WebSocket) {
    let told = async {
        let busy = ServerMsg::Busy {
            message: BUSY_MESSAGE.into(),
        };
        socket.send(Message::Text(busy.to_json().into())).await?;
        socket
            .send(Message::Close(Some(CloseFrame {
                code: 1013,
                reason: "busy".into(),
            })))
            .await
    };
    let _ = tokio::time::timeout(Duration::from_secs(1), told).await;
}

/// One of the [`Study::max_connections`] connections, held from the handshake until both the
/// connection's task and its driver thread have ended (a thread replaying a long block does
/// not notice a lost connection until it reads again), and freed when the upgrade fails.
struct ConnectionSlot(Arc<AtomicUsize>);

impl ConnectionSlot {
    /// A free slot, or None when every one is taken.
    fn take(shared: &Arc<Shared>) -> Option<Self> {
        let max = shared.study.max_connections;
        shared
            .connections
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < max).then_some(n + 1)
            })
            .ok()
            .map(|_| Self(shared.connections.clone()))
    }
}

impl Drop for ConnectionSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Whether a websocket handshake comes from the study's own page: its `Host` names the server
/// by an IP address or `localhost` (what [`Server::url`] and a participant's machine open), not
/// by a name that a foreign site may have pointed at this machine (DNS rebinding), and its
/// `Origin`, which every browser sends, is that same address (a page of another site open in
/// the experimenter's browser cannot drive a participant's session). A client without an
/// `Origin` (not a browser: `bait study bot`) is let in. The reason is for the log.
fn same_site(host: Option<&str>, origin: Option<&str>) -> Result<(), String> {
    let host = host.ok_or("no Host header")?;
    let name = match host.rsplit_once(':') {
        Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) && !name.is_empty() => name,
        _ => host,
    };
    let literal = name.trim_start_matches('[').trim_end_matches(']');
    if !(name.eq_ignore_ascii_case("localhost") || literal.parse::<IpAddr>().is_ok()) {
        return Err(format!("Host {host:?} is neither an IP address nor localhost"));
    }
    match origin {
        None => Ok(()),
        Some(o) if o.eq_ignore_ascii_case(&format!("http://{host}")) => Ok(()),
        Some(o) => Err(format!("Origin {o:?} is not the page's http://{host}")),
    }
}

/// One websocket: frames in to the driver thread, the driver's messages out. The server pings
/// every quarter of [`Study::idle_timeout_ms`]; a connection from which no frame (a message
/// or a pong) arrives for that long is closed, which the driver hears as a lost connection.
async fn client(socket: WebSocket, shared: Arc<Shared>, slot: Arc<ConnectionSlot>) {
    let idle = Duration::from_millis(shared.study.idle_timeout_ms.max(1));
    let (mut sink, mut stream) = socket.split();
    let (in_tx, in_rx) = std::sync::mpsc::sync_channel::<Inbound>(INBOUND_CAPACITY);
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel::<Outbound>(driver::OUTBOUND_CAPACITY);
    let thread_slot = slot.clone();
    let spawned = std::thread::Builder::new()
        .name("study-participant".into())
        .spawn(move || {
            driver::run(shared, in_rx, out_tx);
            drop(thread_slot);
        });
    if let Err(e) = spawned {
        crate::log_line!("study: cannot start a participant thread: {e}");
        return;
    }
    let writer = tokio::spawn(async move {
        let mut ping = tokio::time::interval(idle / 4);
        ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                m = out_rx.recv() => match m {
                    Some(Outbound::Text(t)) => {
                        if sink.send(Message::Text(t.into())).await.is_err() {
                            break;
                        }
                    }
                    Some(Outbound::Close) => {
                        let _ = sink.send(Message::Close(None)).await;
                        break;
                    }
                    None => break,
                },
                _ = ping.tick() => {
                    if sink.send(Message::Ping(Vec::new().into())).await.is_err() {
                        break;
                    }
                }
            }
        }
    });
    loop {
        let frame = match tokio::time::timeout(idle, stream.next()).await {
            Ok(Some(frame)) => frame,
            Ok(None) => break,
            Err(_) => {
                crate::log_line!("study: closed a connection silent for {} ms", idle.as_millis());
                break;
            }
        };
        let inbound = match frame {
            Ok(Message::Text(t)) => match parse_client(t.as_str()) {
                Ok(m) => Inbound::Msg(Instant::now(), m),
                Err(e) => Inbound::Bad(e),
            },
            Ok(Message::Binary(_)) => Inbound::Bad("binary frames are not part of the protocol".into()),
            Ok(Message::Close(_)) | Err(_) => break,
            // A pong (or a ping) is a sign of life and nothing more.
            Ok(_) => continue,
        };
        match in_tx.try_send(inbound) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                crate::log_line!(
                    "study: dropped a connection that sent {INBOUND_CAPACITY} messages faster than its session read them"
                );
                break;
            }
            Err(TrySendError::Disconnected(_)) => break,
        }
    }
    drop(in_tx);
    // A frozen client may never drain its socket: the close is not waited for long.
    let abort = writer.abort_handle();
    if tokio::time::timeout(idle, writer).await.is_err() {
        abort.abort();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_interface_is_opened_at_loopback_and_any_other_address_as_it_is() {
        let url = |a: &str| page_url(a.parse().unwrap());
        assert_eq!(url("0.0.0.0:8080"), "http://127.0.0.1:8080/");
        assert_eq!(url("[::]:8080"), "http://[::1]:8080/");
        assert_eq!(url("127.0.0.1:8080"), "http://127.0.0.1:8080/");
        assert_eq!(url("192.168.1.20:80"), "http://192.168.1.20:80/");
        assert_eq!(url("[fe80::1]:8080"), "http://[fe80::1]:8080/");
    }

    #[test]
    fn only_the_pages_own_address_may_open_a_websocket() {
        for (host, origin) in [
            ("127.0.0.1:8080", Some("http://127.0.0.1:8080")),
            ("localhost:8080", Some("http://localhost:8080")),
            ("[::1]:8080", Some("http://[::1]:8080")),
            ("192.168.1.20:80", Some("http://192.168.1.20:80")),
            ("192.168.1.20", Some("http://192.168.1.20")),
            ("127.0.0.1:8080", None),
        ] {
            assert_eq!(same_site(Some(host), origin), Ok(()), "{host} {origin:?}");
        }
        for (host, origin) in [
            ("127.0.0.1:8080", Some("http://evil.example")),
            ("127.0.0.1:8080", Some("http://127.0.0.1:9999")),
            ("127.0.0.1:8080", Some("null")),
            (
                "rebind.evil.example:8080",
                Some("http://rebind.evil.example:8080"),
            ),
            ("rebind.evil.example:8080", None),
        ] {
            assert!(same_site(Some(host), origin).is_err(), "{host} {origin:?}");
        }
        assert!(same_site(None, None).is_err());
    }
}
