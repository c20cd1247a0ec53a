//! The protocol under random input: sessions fed random sequences of every client message
//! (with values at and beyond their bounds, fields of the wrong type, unknown tags) and of
//! frames that are no message at all (broken JSON, random text, binary frames) never make
//! the server panic, answer with a frame that is no server message, or store a step whose
//! values are not finite or out of order; afterwards a participant still drives the whole
//! study on the same server and database.

mod common;

use bait_study::db::StudyDb;
use bait_study::export::condition_records;
use bait_study::protocol::ServerMsg;
use futures_util::{SinkExt, StreamExt};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// A number a page could send for a bounded field: ordinary values, the bounds' neighbours,
/// huge and tiny magnitudes, and JSON's stand-ins for what is no number.
fn number(rng: &mut impl Rng) -> Value {
    match rng.random_range(0..10) {
        0 => json!(0),
        1 => json!(-1),
        2 => json!(1e308),
        3 => json!(-1e308),
        4 => json!(5e-324),
        5 => Value::Null,
        6 => json!("3"),
        7 => json!(u64::MAX),
        8 => json!(rng.random_range(-10.0..10.0)),
        _ => json!(rng.random_range(1..=7)),
    }
}

/// Text a page could send: plain, empty, long, with control characters or a path.
fn text(rng: &mut impl Rng) -> Value {
    match rng.random_range(0..7) {
        0 => json!(""),
        1 => json!("P1"),
        2 => json!("F-fuzz"),
        3 => json!("x".repeat(rng.random_range(40..5000))),
        4 => json!("\u{1b}[2J\n\r\u{0}..\\/etc"),
        5 => json!(7),
        _ => json!(format!("fz{}", rng.random_range(0..4))),
    }
}

fn truth(rng: &mut impl Rng) -> Value {
    if rng.random_bool(0.5) {
        return Value::Null;
    }
    json!({"phi": number(rng), "z": [number(rng), number(rng)], "overlay": text(rng)})
}

/// One frame of the fuzzed page: a client message of a random type with random fields, or a
/// frame that is no message.
fn frame(rng: &mut impl Rng, last_step: u64) -> Message {
    let msg = match rng.random_range(0..14) {
        0 => json!({"type": "hello", "participant": text(rng), "bot": rng.random_bool(0.3),
                    "user_agent": text(rng), "fresh": rng.random_bool(0.2)}),
        1 => json!({"type": "demographics", "gender": text(rng), "age": number(rng),
                    "av_experience": (["yes", "no", "maybe"][rng.random_range(0..3)])}),
        2 | 3 => json!({"type": "start"}),
        4..=7 => {
            let step = match rng.random_range(0..4) {
                0 => json!(u64::MAX),
                1 => number(rng),
                _ => json!(last_step),
            };
            json!({"type": "input", "step": step, "t": number(rng), "steer": number(rng),
                   "accel": number(rng), "truth": truth(rng)})
        }
        8 => json!({"type": (["hidden", "unfocused"][rng.random_range(0..2)])}),
        9 => json!({"type": "episode_done", "truth": truth(rng)}),
        10 => json!({"type": "likert", "comfort": number(rng), "discomfort": number(rng),
                     "trust": number(rng), "anticipation": number(rng), "comment": text(rng)}),
        11 => json!({"type": "warp", "participant": text(rng)}),
        12 => {
            let broken: String = (0..rng.random_range(0..60))
                .map(|_| char::from(rng.random_range(b' '..=b'~')))
                .collect();
            return Message::Text(format!("{{\"type\":\"input\",{broken}").into());
        }
        _ => {
            let bytes: Vec<u8> = (0..rng.random_range(0..200)).map(|_| rng.random()).collect();
            return Message::Binary(bytes.into());
        }
    };
    Message::Text(msg.to_string().into())
}

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// What a fuzzed page knows of its session: the last step it was sent, how many steps it
/// was sent, and the message a well-behaved page would answer the latest prompt with.
#[derive(Default)]
struct Page {
    last_step: u64,
    steps: usize,
    likerts: usize,
    answer: Option<Value>,
}

/// Reads what the server has sent within `wait`: every text frame must be a server message.
/// Says whether the connection is still open.
async fn drain(ws: &mut Ws, wait: Duration, page: &mut Page, rng: &mut impl Rng) -> bool {
    loop {
        match tokio::time::timeout(wait, ws.next()).await {
            Err(_) => return true,
            Ok(Some(Ok(Message::Text(t)))) => {
                let m: ServerMsg = serde_json::from_str(t.as_str())
                    .unwrap_or_else(|e| panic!("the server sent {t:?}, no server message: {e}"));
                page.answer = match m {
                    ServerMsg::NeedDemographics => {
                        Some(json!({"type": "demographics", "gender": "f", "age": 30, "av_experience": "no"}))
                    }
                    ServerMsg::Welcome { .. }
                    | ServerMsg::Ready { .. }
                    | ServerMsg::Break { .. }
                    | ServerMsg::Interrupted { .. } => Some(json!({"type": "start"})),
                    ServerMsg::Step { step, .. } => {
                        page.last_step = step as u64;
                        page.steps += 1;
                        Some(json!({"type": "input", "step": step, "t": 0.0,
                                    "steer": rng.random_range(-0.5..0.5), "accel": number(rng)}))
                    }
                    ServerMsg::EpisodeEnd { .. } => Some(json!({"type": "episode_done"})),
                    ServerMsg::Likert { .. } => {
                        page.likerts += 1;
                        Some(
                            json!({"type": "likert", "comfort": number(rng), "discomfort": number(rng),
                                    "trust": number(rng), "anticipation": number(rng), "comment": text(rng)}),
                        )
                    }
                    _ => page.answer.take(),
                };
            }
            Ok(Some(Ok(Message::Close(_)))) | Ok(None) | Ok(Some(Err(_))) => return false,
            Ok(Some(Ok(_))) => {}
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_frames_never_break_the_server_or_store_a_bad_step() {
    // The server runs in this process: a panic on any of its threads is seen here.
    let panicked = Arc::new(AtomicBool::new(false));
    let seen = panicked.clone();
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        seen.store(true, Ordering::SeqCst);
        default_hook(info);
    }));

    let tmp = common::temp_dir("fuzz");
    let db = tmp.path().join("study.sqlite");
    let server = common::serve(&db, common::small_study("bait-trust", 1, 6, 15)).await;
    let url = format!("ws://{}/ws", server.addr());
    let (mut steps, mut likerts) = (0, 0);
    for seed in 0..8u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut ws, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
        // A page that mostly answers as a page should, so that the random frames reach every
        // phase of a session (episodes, questionnaires, breaks), not only the lobby.
        let mut page = Page {
            answer: Some(json!({"type": "hello", "participant": format!("fz{seed}")})),
            ..Page::default()
        };
        for _ in 0..300 {
            let f = match page.answer.take() {
                Some(answer) if rng.random_bool(0.7) => Message::Text(answer.to_string().into()),
                answer => {
                    page.answer = answer;
                    frame(&mut rng, page.last_step)
                }
            };
            let wait = Duration::from_millis(rng.random_range(0..20));
            let open = ws.send(f).await.is_ok() && drain(&mut ws, wait, &mut page, &mut rng).await;
            if !open {
                // Taken over, refused, or dropped for flooding: the page connects again.
                (ws, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
                page.answer = Some(json!({"type": "hello", "participant": format!("fz{seed}")}));
            }
        }
        drop(ws);
        (steps, likerts) = (steps + page.steps, likerts + page.likerts);
        assert!(
            !panicked.load(Ordering::SeqCst),
            "seed {seed}: the server panicked"
        );
    }
    // The fuzzed pages' inputs reached episodes and questionnaires, not only the lobby.
    assert!(
        steps > 100 && likerts > 4,
        "the fuzzed sessions drove {steps} steps, {likerts} questionnaires"
    );

    // The server still serves a whole study, on the database the fuzzing wrote to.
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(common::scripted_person(&server, "after1", None).await);
    assert!(!panicked.load(Ordering::SeqCst), "the server panicked");
    server.stop().await;

    // Every stored step is finite and in order, whatever was sent.
    let db = StudyDb::open_read_only(&db).unwrap();
    let records = condition_records(&db, "bait-trust").unwrap();
    assert!(!records.steps.is_empty());
    for e in &records.episodes {
        let steps: Vec<_> = records
            .steps
            .iter()
            .filter(|s| (s.trial, s.episode) == (e.trial, e.episode))
            .collect();
        for (i, s) in steps.iter().enumerate() {
            assert_eq!(
                s.step, i,
                "trial {} episode {}: steps in order",
                e.trial, e.episode
            );
            assert!(s.numbers().all(f64::is_finite), "{s:?}");
        }
    }
}
