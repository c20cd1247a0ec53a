//! Shared helpers of the study's integration tests: a small study on a temporary database,
//! served in-process on 127.0.0.1, port 0.

#![allow(dead_code)]

use bait::Config;
use bait_study::server::Server;
use bait_study::{Study, StudyOptions};
use tempfile::TempDir;

/// A fresh temporary folder, removed when the returned guard is dropped.
pub fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bait-study-{name}-"))
        .tempdir()
        .unwrap()
}

/// A short study: `steps` steps per episode, `episodes` per condition.
pub fn small_study(conditions: &str, episodes: usize, steps: usize, step_ms: u64) -> Study {
    let mut cfg = Config::default();
    cfg.experiment.steps = steps;
    Study::new(
        cfg,
        &StudyOptions {
            episodes,
            conditions: conditions.into(),
            step_ms,
            countdown_ms: 0,
            input_grace_ms: 500,
            ..StudyOptions::default()
        },
    )
    .unwrap()
}

/// Starts a server on 127.0.0.1:0.
pub async fn serve(db: &std::path::Path, study: Study) -> Server {
    Server::start(db, "127.0.0.1", 0, study).await.unwrap()
}

use bait_study::protocol::ServerMsg;
use futures_util::{SinkExt, StreamExt};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// A raw websocket client speaking the protocol by hand.
pub struct Client {
    ws: tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
}

impl Client {
    /// Connects to a server's websocket.
    pub async fn connect(server: &Server) -> Self {
        let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{}/ws", server.addr()))
            .await
            .unwrap();
        Self { ws }
    }

    /// Sends a text frame.
    pub async fn send_text(&mut self, text: &str) {
        self.ws.send(Message::Text(text.into())).await.unwrap();
    }

    /// Sends a message given as JSON.
    pub async fn send(&mut self, v: serde_json::Value) {
        self.send_text(&v.to_string()).await;
    }

    /// Sends a frame, telling whether the socket took it.
    pub async fn try_send(&mut self, m: Message) -> bool {
        self.ws.send(m).await.is_ok()
    }

    /// The next server message (None when the socket closes); fails after 10 s.
    pub async fn recv(&mut self) -> Option<ServerMsg> {
        loop {
            let frame = tokio::time::timeout(Duration::from_secs(10), self.ws.next())
                .await
                .expect("the server answers within 10 s");
            match frame {
                Some(Ok(Message::Text(t))) => return Some(serde_json::from_str(t.as_str()).unwrap()),
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return None,
                Some(Ok(_)) => continue,
            }
        }
    }

    /// Skips messages until one `pred` accepts.
    pub async fn until(&mut self, mut pred: impl FnMut(&ServerMsg) -> bool) -> ServerMsg {
        loop {
            let m = self.recv().await.expect("socket open");
            if pred(&m) {
                return m;
            }
        }
    }

    /// Closes the socket abruptly (drops the connection).
    pub async fn vanish(self) {
        drop(self.ws);
    }
}

/// Says hello as a person and answers the demographics when asked.
pub async fn hello(c: &mut Client, id: &str) -> ServerMsg {
    c.send(serde_json::json!({"type": "hello", "participant": id}))
        .await;
    let m = c.recv().await.unwrap();
    if m == ServerMsg::NeedDemographics {
        c.send(serde_json::json!({"type": "demographics", "gender": "f", "age": 31, "av_experience": "yes"}))
            .await;
        return c.recv().await.unwrap();
    }
    m
}

/// Where a scripted person stops: (block, episode, step) — it vanishes after sending the
/// input of that step.
pub type StopAt = Option<(usize, usize, usize)>;

/// A scripted person: a constant input each step, Likert answers 5, 3, 6, 2; returns
/// whether it reached the end.
pub async fn scripted_person(server: &Server, id: &str, stop_at: StopAt) -> bool {
    let mut c = Client::connect(server).await;
    hello(&mut c, id).await;
    let mut block = 0;
    let mut episode = 0;
    loop {
        let Some(m) = c.recv().await else { return false };
        match m {
            ServerMsg::Ready { .. } | ServerMsg::Break { .. } => c.send(serde_json::json!({"type": "start"})).await,
            ServerMsg::Episode { block: b, episode: e, .. } => {
                block = b;
                episode = e;
            }
            ServerMsg::Step { step, .. } => {
                c.send(serde_json::json!({"type": "input", "step": step, "t": 0.0, "steer": 0.02, "accel": 0.3}))
                    .await;
                if stop_at == Some((block, episode, step)) {
                    // Let the server take the input, then drop the connection mid-step.
                    tokio::time::sleep(Duration::from_millis(5)).await;
                    c.vanish().await;
                    return false;
                }
            }
            ServerMsg::EpisodeEnd { .. } => c.send(serde_json::json!({"type": "episode_done"})).await,
            ServerMsg::Likert { .. } => {
                c.send(serde_json::json!({"type": "likert", "comfort": 5, "discomfort": 3, "trust": 6, "anticipation": 2}))
                    .await
            }
            ServerMsg::Done => return true,
            other => panic!("unexpected {other:?}"),
        }
    }
}

/// Lets a scripted person drive on `server` until `stop_at`, stops the server there (the
/// episode in flight is lost), and starts a new server on the same database.
pub async fn serve_again_after(
    server: Server,
    db: &std::path::Path,
    study: Study,
    stop_at: (usize, usize, usize),
) -> Server {
    let mut c = Client::connect(&server).await;
    hello(&mut c, "P01").await;
    let (mut block, mut episode) = (0, 0);
    loop {
        match c.recv().await.expect("open") {
            ServerMsg::Ready { .. } | ServerMsg::Break { .. } => c.send(serde_json::json!({"type": "start"})).await,
            ServerMsg::Episode { block: b, episode: e, .. } => {
                block = b;
                episode = e;
            }
            ServerMsg::Step { step, .. } => {
                c.send(serde_json::json!({"type": "input", "step": step, "t": 0.0, "steer": 0.02, "accel": 0.3}))
                    .await;
                if (block, episode, step) == stop_at {
                    break;
                }
            }
            ServerMsg::EpisodeEnd { .. } => c.send(serde_json::json!({"type": "episode_done"})).await,
            ServerMsg::Likert { .. } => {
                c.send(serde_json::json!({"type": "likert", "comfort": 5, "discomfort": 3, "trust": 6, "anticipation": 2}))
                    .await
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    server.stop().await;
    drop(c);
    serve(db, study).await
}

use bait_lab::records::StepRecord;
use bait_study::export::LiveRow;

/// The header line of `<condition>/live.csv`.
pub const LIVE_HEADER: &str = "participant,trial,episode,step,input_steer,input_accel,input_samples,\
                               invalid_inputs,late_inputs,latency_ms,plan_ms,filter_ms,wall_ms,\
                               to_robot_x,to_robot_y,to_robot_theta,to_robot_v,\
                               to_human_x,to_human_y,to_human_theta,to_human_v";

/// The header line of `sessions.csv`.
pub const SESSIONS_HEADER: &str = "id,participant,started_ms,ended_ms,end_reason,user_agent,\
                                   resumed_block,resumed_episode,invalid_inputs,bad_messages";

/// The rows of the CSV file at `path`, whose header line must be `header`.
fn csv_rows<T: serde::de::DeserializeOwned>(path: &std::path::Path, header: &str) -> Vec<T> {
    let text = std::fs::read_to_string(path).unwrap();
    assert_eq!(text.lines().next(), Some(header), "{}", path.display());
    csv::Reader::from_reader(text.as_bytes())
        .deserialize()
        .map(|r| r.unwrap())
        .collect()
}

/// `<condition>/live.csv` of the export at `out` of the database at `db`, checked against
/// the database read directly: one row per step of the condition's finished episodes
/// (blocks ≥ 1), by participant number, episode and step, each cell as stored, and row i
/// is of the step of row i of `<condition>/steps.csv`. Returns the rows.
pub fn checked_live_rows(db: &std::path::Path, out: &std::path::Path, condition: &str) -> Vec<LiveRow> {
    let live: Vec<LiveRow> = csv_rows(&out.join(condition).join("live.csv"), LIVE_HEADER);
    let conn = rusqlite::Connection::open(db).unwrap();
    let mut st = conn
        .prepare(
            "SELECT e.participant, s.trial, s.episode, s.step, s.input_steer, s.input_accel, \
             s.input_samples, s.invalid_inputs, s.late_inputs, s.latency_ms, s.plan_ms, s.filter_ms, \
             s.wall_ms, s.to_robot_x, s.to_robot_y, s.to_robot_theta, s.to_robot_v, \
             s.to_human_x, s.to_human_y, s.to_human_theta, s.to_human_v \
             FROM steps s JOIN episodes e ON s.episode_id = e.id \
             WHERE e.controller = ?1 AND e.block >= 1 AND e.status = 'finished' \
             ORDER BY e.trial, e.episode, s.step",
        )
        .unwrap();
    let stored: Vec<LiveRow> = st
        .query_map([condition], |r| {
            Ok(LiveRow {
                participant: r.get(0)?,
                trial: r.get(1)?,
                episode: r.get(2)?,
                step: r.get(3)?,
                input_steer: r.get(4)?,
                input_accel: r.get(5)?,
                input_samples: r.get(6)?,
                invalid_inputs: r.get(7)?,
                late_inputs: r.get(8)?,
                latency_ms: r.get(9)?,
                plan_ms: r.get(10)?,
                filter_ms: r.get(11)?,
                wall_ms: r.get(12)?,
                to_robot_x: r.get(13)?,
                to_robot_y: r.get(14)?,
                to_robot_theta: r.get(15)?,
                to_robot_v: r.get(16)?,
                to_human_x: r.get(17)?,
                to_human_y: r.get(18)?,
                to_human_theta: r.get(19)?,
                to_human_v: r.get(20)?,
            })
        })
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(
        live, stored,
        "{condition}/live.csv: the stored steps, row for row"
    );
    let steps = csv::Reader::from_path(out.join(condition).join("steps.csv"))
        .unwrap()
        .deserialize::<StepRecord>()
        .map(|r| r.unwrap())
        .map(|s| (s.trial, s.episode, s.step))
        .collect::<Vec<_>>();
    let keys: Vec<_> = live.iter().map(|l| (l.trial, l.episode, l.step)).collect();
    assert_eq!(keys, steps, "{condition}: live.csv's rows are steps.csv's");
    live
}

/// A row of `sessions.csv`, as the test reads it.
pub type SessionCells = (
    i64,
    String,
    i64,
    Option<i64>,
    Option<String>,
    String,
    usize,
    usize,
    usize,
    usize,
);

/// `sessions.csv` of the export at `out` of the database at `db`, checked against the
/// database read directly: every row of `sessions`, by id, NULL as an empty cell (the user
/// agents here are plain text). Returns the rows.
pub fn checked_sessions(db: &std::path::Path, out: &std::path::Path) -> Vec<SessionCells> {
    let exported: Vec<SessionCells> = csv_rows(&out.join("sessions.csv"), SESSIONS_HEADER);
    let conn = rusqlite::Connection::open(db).unwrap();
    let mut st = conn
        .prepare(
            "SELECT id, participant, started_ms, ended_ms, end_reason, coalesce(user_agent, ''), \
             resumed_block, resumed_episode, invalid_inputs, bad_messages FROM sessions ORDER BY id",
        )
        .unwrap();
    let stored: Vec<SessionCells> = st
        .query_map([], |r| {
            Ok((
                r.get(0)?,
                r.get(1)?,
                r.get(2)?,
                r.get(3)?,
                r.get(4)?,
                r.get(5)?,
                r.get(6)?,
                r.get(7)?,
                r.get(8)?,
                r.get(9)?,
            ))
        })
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(exported, stored, "sessions.csv: every session row");
    exported
}

/// The participant ids of the database at `db`, by participant number.
pub fn participant_ids(db: &std::path::Path) -> Vec<String> {
    bait_study::db::StudyDb::open_read_only(db)
        .unwrap()
        .participants()
        .unwrap()
        .into_iter()
        .map(|p| p.participant)
        .collect()
}
