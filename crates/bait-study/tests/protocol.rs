//! The protocol under bad input: a second live tab takes the session over from the first; malformed, oversized and
//! binary frames are answered with an error and the session goes on (a frame beyond the
//! transport limit drops only that connection); NaN and out-of-range inputs are clamped and
//! counted; Likert values outside 1–7 are refused and asked again; bad demographics, and a
//! fresh id asked for by a person or from a bad prefix, are refused; a client that floods
//! frames and never reads is dropped; the server keeps serving throughout.

mod common;

use bait_lab::records::{EpisodeRecord, StepRecord};
use bait_study::db::StudyDb;
use bait_study::protocol::ServerMsg;
use common::{hello, Client};
use futures_util::{SinkExt, StreamExt};
use serde_json::json;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

fn is_error(m: &ServerMsg) -> bool {
    matches!(m, ServerMsg::Error { .. })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_never_breaks_a_session_or_the_database() {
    let tmp = common::temp_dir("protocol");
    let dir = tmp.path();
    let db = dir.join("study.sqlite");
    let server = common::serve(&db, common::small_study("bait-trust", 1, 3, 40)).await;

    // Bad first messages and bad demographics.
    let mut c = Client::connect(&server).await;
    c.send_text("{not json").await;
    assert!(is_error(&c.recv().await.unwrap()));
    c.send(json!({"type": "start"})).await;
    assert!(is_error(&c.recv().await.unwrap()), "hello comes first");
    c.send(json!({"type": "hello", "participant": "../etc/passwd"}))
        .await;
    assert!(is_error(&c.recv().await.unwrap()), "ids are plain");
    // A fresh id is for bots, from a plain prefix short enough for any number after it.
    c.send(json!({"type": "hello", "participant": "P", "fresh": true}))
        .await;
    assert!(is_error(&c.recv().await.unwrap()), "a person types their id");
    let long = "b".repeat(45);
    c.send(json!({"type": "hello", "participant": long, "bot": true, "fresh": true}))
        .await;
    assert!(is_error(&c.recv().await.unwrap()), "a prefix of 45 characters");
    for (prefix, why) in [
        ("", "no prefix: ids a person may type"),
        ("bot-7", "a digit last: bot-70, bot-71 …"),
    ] {
        c.send(json!({"type": "hello", "participant": prefix, "bot": true, "fresh": true}))
            .await;
        let reply = c.recv().await.unwrap();
        assert!(
            matches!(&reply, ServerMsg::Error { message }
                if message.contains("1-44") && message.contains("no digit")),
            "{why}: {reply:?}"
        );
    }
    c.send(json!({"type": "hello", "participant": "P1"})).await;
    assert_eq!(c.recv().await.unwrap(), ServerMsg::NeedDemographics);
    c.send(json!({"type": "demographics", "gender": "m", "age": 300, "av_experience": "yes"}))
        .await;
    assert!(is_error(&c.recv().await.unwrap()));
    c.send(json!({"type": "demographics", "gender": "m", "age": 40, "av_experience": "maybe"}))
        .await;
    assert!(is_error(&c.recv().await.unwrap()));
    c.send(json!({"type": "demographics", "gender": "m", "age": 40, "av_experience": "no"}))
        .await;
    assert!(matches!(
        c.recv().await.unwrap(),
        ServerMsg::Welcome { resumed: false, .. }
    ));

    // A second tab for the same participant takes the session over (a connection that
    // dropped without closing would otherwise hold it until its pings went unanswered); the
    // first is told so and closed.
    let mut second = Client::connect(&server).await;
    second.send(json!({"type": "hello", "participant": "P1"})).await;
    assert!(matches!(
        second.recv().await.unwrap(),
        ServerMsg::Welcome { resumed: true, .. }
    ));
    let ServerMsg::Refused { message } = c.until(|m| matches!(m, ServerMsg::Refused { .. })).await else {
        unreachable!()
    };
    assert!(message.contains("another tab"), "{message}");
    assert!(c.recv().await.is_none(), "the replaced socket is closed");
    let mut c = second;

    // Oversized (beyond the message limit) and binary frames: an error, the session goes on.
    c.until(|m| matches!(m, ServerMsg::Ready { .. })).await;
    let big = json!({"type": "start", "pad": "x".repeat(bait_study::protocol::MAX_MESSAGE_BYTES + 4000)})
        .to_string();
    c.send_text(&big).await;
    assert!(is_error(&c.recv().await.unwrap()));
    assert!(c.try_send(Message::Binary(vec![1u8, 2, 3].into())).await);
    assert!(is_error(&c.recv().await.unwrap()));
    c.send(json!({"type": "start"})).await;

    // Practice and the condition: NaN (null), huge and wrong-step inputs.
    let mut steps = 0;
    loop {
        match c.recv().await.unwrap() {
            ServerMsg::Step { step, .. } => {
                steps += 1;
                c.send(json!({"type": "input", "step": step, "t": 0.0, "steer": null, "accel": 1e300}))
                    .await;
                c.send(json!({"type": "input", "step": step + 7, "steer": 0.0, "accel": 0.0}))
                    .await;
                c.send(json!({"type": "input", "step": step, "t": "soon", "steer": 0.0}))
                    .await;
            }
            ServerMsg::EpisodeEnd { .. } => c.send(json!({"type": "episode_done"})).await,
            ServerMsg::Break { .. } => c.send(json!({"type": "start"})).await,
            ServerMsg::Error { .. } | ServerMsg::Episode { .. } => {}
            ServerMsg::Likert { .. } => break,
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(steps, 6);
    // Likert values outside 1–7 or fractional: refused, asked again.
    for bad in [json!(8), json!(0), json!(3.5), json!(-1)] {
        c.send(json!({"type": "likert", "comfort": bad, "discomfort": 2, "trust": 3, "anticipation": 4}))
            .await;
        assert!(is_error(&c.recv().await.unwrap()));
        assert!(matches!(c.recv().await.unwrap(), ServerMsg::Likert { .. }));
    }
    c.send(json!({"type": "likert", "comfort": 7, "discomfort": 2, "trust": 3, "anticipation": 4, "comment": " ok "}))
        .await;
    assert_eq!(c.recv().await.unwrap(), ServerMsg::Done);

    // A frame beyond the transport limit drops that connection only.
    let mut rude = Client::connect(&server).await;
    rude.send(json!({"type": "hello", "participant": "P2"})).await;
    assert_eq!(rude.recv().await.unwrap(), ServerMsg::NeedDemographics);
    let _ = rude.try_send(Message::Text("x".repeat(200_000).into())).await;
    assert!(rude.recv().await.is_none(), "closed");
    let mut after = Client::connect(&server).await;
    assert!(
        matches!(hello(&mut after, "P3").await, ServerMsg::Welcome { .. }),
        "the server still serves"
    );
    server.stop().await;

    let db = StudyDb::open_read_only(&db).unwrap();
    // Every step stored once, each with its clamped input (steer 0, accel at the bound).
    assert_eq!(db.count("SELECT count(*) FROM steps").unwrap(), 6);
    assert_eq!(
        db.count("SELECT count(*) FROM steps WHERE input_steer = 0.0 AND input_accel = 0.5")
            .unwrap(),
        6
    );
    assert_eq!(db.count("SELECT sum(invalid_inputs) FROM steps").unwrap(), 6);
    // Inputs tagged with another step are counted, not applied (the last step's may arrive
    // after its window closed).
    assert!(db.count("SELECT sum(late_inputs) FROM steps").unwrap() >= 4);
    assert_eq!(
        db.count("SELECT count(*) FROM responses WHERE comfort = 7 AND comment = 'ok'")
            .unwrap(),
        1
    );
    assert_eq!(
        db.count("SELECT count(*) FROM participants WHERE participant = 'P2'")
            .unwrap(),
        0,
        "P2 never registered"
    );
    assert_eq!(
        db.count("SELECT count(*) FROM sessions WHERE participant = 'P1' AND end_reason = 'done'")
            .unwrap(),
        1
    );
    assert_eq!(
        db.count(
            "SELECT count(*) FROM sessions WHERE participant = 'P1' AND end_reason = 'replaced by a newer connection'"
        )
        .unwrap(),
        1
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_locked_read_only_foreign_or_mismatched_database_is_a_clear_error_at_start() {
    let tmp = common::temp_dir("dbopen");
    let dir = tmp.path();
    let db = dir.join("study.sqlite");
    let study = || common::small_study("bait-trust", 1, 3, 40);
    // An address that cannot be bound is refused before the database is made: a new study
    // file was left behind, holding the study's description.
    for host in ["999.1.1.1", ""] {
        let err = bait_study::server::Server::start(&db, host, 0, study())
            .await
            .err()
            .unwrap();
        assert!(
            err.is_input() && err.to_string().contains("cannot listen"),
            "{err}"
        );
        assert!(!db.exists(), "{host}");
    }
    let first = common::serve(&db, study()).await;
    let err = bait_study::server::Server::start(&db, "127.0.0.1", 0, study())
        .await
        .err()
        .unwrap();
    assert!(err.is_input());
    assert!(err.to_string().contains("locked"), "{err}");
    first.stop().await;

    let other =
        bait_study::server::Server::start(&db, "127.0.0.1", 0, common::small_study("bait-infl", 1, 3, 40))
            .await
            .err()
            .unwrap();
    assert!(other.to_string().contains("different study"), "{other}");
    // Another step length: episodes of two timings would be mixed in one database.
    let slower =
        bait_study::server::Server::start(&db, "127.0.0.1", 0, common::small_study("bait-trust", 1, 3, 80))
            .await
            .err()
            .unwrap();
    assert!(slower.is_input());
    assert!(
        slower.to_string().contains("different study")
            && slower
                .to_string()
                .contains("`step_ms` is `40` there and `80` now"),
        "{slower}"
    );

    // Another build of the model: its finished episodes would be replayed through another
    // model on resuming. The study's own build starts again.
    let this = bait_lab::experiment::MODEL_BUILD;
    let set_build = |build: &str| {
        let conn = rusqlite::Connection::open(&db).unwrap();
        let n = conn
            .execute("UPDATE meta SET value = ?1 WHERE key = 'model_build'", [build])
            .unwrap();
        assert_eq!(n, 1, "the database records its model build");
    };
    set_build("0123456789abcdef");
    let rebuilt = bait_study::server::Server::start(&db, "127.0.0.1", 0, study())
        .await
        .err()
        .unwrap();
    assert!(rebuilt.is_input());
    assert!(
        rebuilt.to_string().contains(&format!(
            "`model_build` is `0123456789abcdef` there and `{this}` now"
        )),
        "{rebuilt}"
    );
    set_build(this);
    common::serve(&db, study()).await.stop().await;

    let mut perms = std::fs::metadata(&db).unwrap().permissions();
    perms.set_readonly(true);
    std::fs::set_permissions(&db, perms.clone()).unwrap();
    let ro = bait_study::server::Server::start(&db, "127.0.0.1", 0, study())
        .await
        .err()
        .unwrap();
    assert!(ro.to_string().contains("read-only"), "{ro}");
    #[allow(clippy::permissions_set_readonly_false)]
    perms.set_readonly(false);
    std::fs::set_permissions(&db, perms).unwrap();
    // After all that, the database is intact and serves again.
    common::serve(&db, study()).await.stop().await;

    let junk = dir.join("junk.sqlite");
    std::fs::write(
        &junk,
        b"this is not a database, just some text that is long enough to look like a header",
    )
    .unwrap();
    let e = bait_study::server::Server::start(&junk, "127.0.0.1", 0, study())
        .await
        .err()
        .unwrap();
    assert!(e.to_string().contains("not a SQLite database"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_websocket_from_another_site_or_a_rebound_name_is_refused() {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let tmp = common::temp_dir("origin");
    let server = common::serve(
        &tmp.path().join("study.sqlite"),
        common::small_study("bait-trust", 1, 3, 40),
    )
    .await;
    let addr = server.addr();
    let handshake = |host: String, origin: Option<String>| async move {
        let mut req = format!("ws://{addr}/ws").into_client_request().unwrap();
        req.headers_mut().insert("host", host.parse().unwrap());
        if let Some(o) = origin {
            req.headers_mut().insert("origin", o.parse().unwrap());
        }
        tokio_tungstenite::connect_async(req).await.map(|_| ())
    };
    let own = addr.to_string();
    assert!(
        handshake(own.clone(), Some(format!("http://{own}")))
            .await
            .is_ok(),
        "the page's own origin"
    );
    assert!(
        handshake(own.clone(), None).await.is_ok(),
        "a client that is no browser"
    );
    let foreign = handshake(own.clone(), Some("http://evil.example".into())).await;
    assert!(foreign.is_err(), "another site's page");
    let port = addr.port();
    let rebound = handshake(
        format!("rebind.evil.example:{port}"),
        Some(format!("http://rebind.evil.example:{port}")),
    )
    .await;
    assert!(rebound.is_err(), "a name pointed at this machine");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_connection_is_closed_and_its_participant_can_come_back() {
    let tmp = common::temp_dir("idle");
    let mut study = common::small_study("bait-trust", 1, 3, 40);
    study.idle_timeout_ms = 400;
    let server = common::serve(&tmp.path().join("study.sqlite"), study).await;
    let mut frozen = Client::connect(&server).await;
    assert!(matches!(
        hello(&mut frozen, "P1").await,
        ServerMsg::Welcome { .. }
    ));
    // The client stops reading, as a frozen tab or a half-open connection does: it answers
    // none of the server's pings. Its session ends, so the participant is not locked out.
    tokio::time::sleep(std::time::Duration::from_millis(1500)).await;
    let mut back = Client::connect(&server).await;
    let m = hello(&mut back, "P1").await;
    assert!(matches!(m, ServerMsg::Welcome { resumed: true, .. }), "{m:?}");
    drop(frozen);
}

/// Answers a step with the constant input of these tests.
async fn input(c: &mut Client, step: usize) {
    c.send(json!({"type": "input", "step": step, "t": 0.0, "steer": 0.0, "accel": 0.2}))
        .await
}

/// Drives the practice episode of a person who has said hello: one input per step.
async fn drive_practice(c: &mut Client) {
    c.until(|m| matches!(m, ServerMsg::Ready { .. })).await;
    c.send(json!({"type": "start"})).await;
    loop {
        match c.recv().await.unwrap() {
            ServerMsg::Step { step, .. } => input(c, step).await,
            ServerMsg::EpisodeEnd { .. } => c.send(json!({"type": "episode_done"})).await,
            ServerMsg::Break { .. } => return,
            ServerMsg::Episode { .. } => {}
            other => panic!("unexpected {other:?}"),
        }
    }
}

/// Drives one episode to its end, an input each step; the steps it was sent.
async fn drive_episode(c: &mut Client) -> Vec<usize> {
    let mut driven = Vec::new();
    loop {
        match c.recv().await.unwrap() {
            ServerMsg::Step { step, .. } => {
                driven.push(step);
                input(c, step).await;
            }
            ServerMsg::EpisodeEnd { .. } => {
                c.send(json!({"type": "episode_done"})).await;
                return driven;
            }
            ServerMsg::Episode { .. } => {}
            other => panic!("unexpected {other:?}"),
        }
    }
}

/// The study of the interruption test: two episodes of six steps against bait-trust.
fn interruption_study() -> bait_study::Study {
    let mut study = common::small_study("bait-trust", 2, 6, 30);
    study.max_missed_steps = 2;
    study.input_grace_ms = 0;
    // Long enough for the page's `hidden` to arrive within it.
    study.countdown_ms = 300;
    study
}

/// The exported records of the condition, and the (aborted, finished) episodes of block 1.
fn condition_of(db: &std::path::Path) -> (Vec<EpisodeRecord>, Vec<StepRecord>, (i64, i64)) {
    let db = StudyDb::open_read_only(db).unwrap();
    let records = bait_study::export::condition_records(&db, "bait-trust").unwrap();
    let (episodes, steps) = (records.episodes, records.steps);
    let count = |status: &str| {
        db.count(&format!(
            "SELECT count(*) FROM episodes WHERE block = 1 AND status = '{status}'"
        ))
        .unwrap()
    };
    (episodes, steps, (count("aborted"), count("finished")))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_episode_without_input_or_behind_a_hidden_or_unfocused_page_is_stopped_and_driven_again() {
    let tmp = common::temp_dir("missed");
    let db = tmp.path().join("study.sqlite");
    let server = common::serve(&db, interruption_study()).await;
    let mut c = Client::connect(&server).await;
    hello(&mut c, "P1").await;
    drive_practice(&mut c).await;
    c.send(json!({"type": "start"})).await;
    assert_eq!(drive_episode(&mut c).await.len(), 6);

    // A page that stopped running: its socket stays open (the client library answers the
    // server's pings) but no input comes. Once this episode was stored as driven.
    let stopped = c.until(|m| matches!(m, ServerMsg::Interrupted { .. })).await;
    let ServerMsg::Interrupted {
        block,
        episode,
        message,
        ..
    } = stopped
    else {
        unreachable!()
    };
    assert_eq!((block, episode), (1, 1));
    assert!(
        message.contains("no input arrived from the page for 2 steps"),
        "{message}"
    );
    // The page is hidden during the countdown of the episode driven again, then its window
    // loses the focus during its steps: each time it is stopped.
    c.send(json!({"type": "start"})).await;
    c.until(|m| matches!(m, ServerMsg::Episode { .. })).await;
    // In either order: the second of the two is dropped while the server waits for Start.
    c.send(json!({"type": "hidden"})).await;
    c.send(json!({"type": "unfocused"})).await;
    let m = c.recv().await.unwrap();
    assert!(
        matches!(&m, ServerMsg::Interrupted { message, .. } if message.contains("hidden")),
        "{m:?}"
    );
    c.send(json!({"type": "start"})).await;
    let mut steps = 0;
    loop {
        match c.recv().await.unwrap() {
            ServerMsg::Step { step, .. } if step < 3 => input(&mut c, step).await,
            ServerMsg::Step { .. } => {
                // A switch of tabs makes a page say both: the second is dropped, not an error.
                c.send(json!({"type": "unfocused"})).await;
                c.send(json!({"type": "hidden"})).await;
                break;
            }
            ServerMsg::Episode { .. } => {}
            other => panic!("unexpected {other:?}"),
        }
        steps += 1;
    }
    assert_eq!(steps, 4, "the episode message and steps 0-2");
    let m = c
        .until(|m| {
            assert!(
                matches!(m, ServerMsg::Step { .. } | ServerMsg::Interrupted { .. }),
                "{m:?}"
            );
            matches!(m, ServerMsg::Interrupted { .. })
        })
        .await;
    assert!(
        matches!(&m, ServerMsg::Interrupted { message, .. } if message.contains("lost the focus")),
        "{m:?}"
    );
    // Driven through at last: six steps, as a new attempt from the start. The Start button
    // clicked twice sends a second `start`, which the countdown ignores, as the wait for
    // Start ignored the second of the two leaving messages (no error: `drive_episode`
    // refuses any).
    c.send(json!({"type": "start"})).await;
    c.send(json!({"type": "start"})).await;
    assert_eq!(drive_episode(&mut c).await, (0..6).collect::<Vec<_>>());
    c.until(|m| matches!(m, ServerMsg::Likert { .. })).await;
    server.stop().await;

    // The same person driving straight through, on a new database: the records are the
    // same, so the controller and the filter were restored to where episode 1 began.
    let straight_db = tmp.path().join("straight.sqlite");
    let server = common::serve(&straight_db, interruption_study()).await;
    let mut c = Client::connect(&server).await;
    hello(&mut c, "P1").await;
    drive_practice(&mut c).await;
    c.send(json!({"type": "start"})).await;
    drive_episode(&mut c).await;
    drive_episode(&mut c).await;
    c.until(|m| matches!(m, ServerMsg::Likert { .. })).await;
    server.stop().await;
    let (episodes, steps, counts) = condition_of(&db);
    assert_eq!(counts, (3, 2), "three attempts aborted, two episodes finished");
    let (straight_episodes, straight_steps, straight_counts) = condition_of(&straight_db);
    assert_eq!(straight_counts, (0, 2));
    assert_eq!(steps.len(), 12);
    assert_eq!(steps, straight_steps);
    assert_eq!(episodes, straight_episodes);
    let out = tmp.path().join("export");
    let exported = bait_study::export::export(&db, &out).unwrap();
    assert_eq!(exported.conditions[0].aborted, 3, "the export tells of them");
    // live.csv holds the finished episodes' steps only, as steps.csv does: not the steps of
    // the aborted attempts.
    let live = common::checked_live_rows(&db, &out, "bait-trust");
    assert_eq!(live.len(), 12);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_beyond_the_limit_are_told_the_server_is_busy_until_one_closes() {
    let tmp = common::temp_dir("cap");
    let mut study = common::small_study("bait-trust", 1, 3, 40);
    study.max_connections = 2;
    let server = common::serve(&tmp.path().join("study.sqlite"), study).await;
    let first = Client::connect(&server).await;
    let mut second = Client::connect(&server).await;
    // Once each connection took a thread of its own, without end. The third is told why it
    // is not served (a page cannot read a refused handshake's status), and closed.
    let mut third = Client::connect(&server).await;
    assert_eq!(
        third.recv().await,
        Some(ServerMsg::Busy {
            message: bait_study::server::BUSY_MESSAGE.into()
        })
    );
    assert_eq!(third.recv().await, None, "the busy connection is closed");
    assert!(
        matches!(
            hello(&mut second, "P2").await,
            ServerMsg::NeedDemographics | ServerMsg::Welcome { .. }
        ),
        "the connections within the limit are served"
    );
    first.vanish().await;
    let until = std::time::Instant::now() + std::time::Duration::from_secs(10);
    loop {
        let mut next = Client::connect(&server).await;
        next.send(json!({"type": "hello", "participant": "P3"})).await;
        match next.recv().await {
            Some(ServerMsg::Busy { .. }) => {}
            Some(m) => {
                assert_eq!(
                    m,
                    ServerMsg::NeedDemographics,
                    "the freed slot serves a new participant"
                );
                break;
            }
            None => panic!("a connection closed without a word"),
        }
        assert!(
            std::time::Instant::now() < until,
            "the closed connection's slot is freed"
        );
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn demographics_are_plain_text_counted_in_characters_and_a_person_reports_no_truth() {
    let tmp = common::temp_dir("demo");
    let db = tmp.path().join("study.sqlite");
    let server = common::serve(&db, common::small_study("bait-trust", 1, 3, 40)).await;
    let mut c = Client::connect(&server).await;
    // A user agent of 20 KB (within a message's 32 KB) is stored cut to its first characters.
    let user_agent = "é".repeat(10_000);
    c.send(json!({"type": "hello", "participant": "P1", "user_agent": user_agent}))
        .await;
    assert_eq!(c.recv().await.unwrap(), ServerMsg::NeedDemographics);
    for bad in [
        "f\u{1b}[2J",
        "f\nm",
        "f\u{202e}m",
        "\u{200b}",
        "f\u{061c}m",
        "\u{feff}f",
        "f\u{2060}m",
    ] {
        c.send(json!({"type": "demographics", "gender": bad, "age": 30, "av_experience": "no"}))
            .await;
        let m = c.recv().await.unwrap();
        assert!(
            matches!(&m, ServerMsg::Error { message } if message.contains("gender")),
            "{bad:?}: {m:?}"
        );
    }
    c.send(json!({"type": "demographics", "gender": "é".repeat(65), "age": 30, "av_experience": "no"}))
        .await;
    assert!(is_error(&c.recv().await.unwrap()), "65 characters");
    // 64 characters of two bytes each: within the limit, which counts characters.
    let gender = "é".repeat(64);
    c.send(json!({"type": "demographics", "gender": gender, "age": 30, "av_experience": "no"}))
        .await;
    assert!(matches!(c.recv().await.unwrap(), ServerMsg::Welcome { .. }));
    // A person's client that reports a latent state: only a bot's is stored.
    let truth = json!({"phi": 0.9, "z": [0.5, 0.5], "overlay": "spike"});
    c.until(|m| matches!(m, ServerMsg::Ready { .. })).await;
    c.send(json!({"type": "start"})).await;
    loop {
        match c.recv().await.unwrap() {
            ServerMsg::Step { step, .. } => {
                c.send(json!({"type": "input", "step": step, "t": 0.0, "steer": 0.0, "accel": 0.2, "truth": truth}))
                    .await
            }
            ServerMsg::EpisodeEnd { .. } => {
                c.send(json!({"type": "episode_done", "truth": truth})).await
            }
            ServerMsg::Break { .. } => break,
            ServerMsg::Episode { .. } => {}
            other => panic!("unexpected {other:?}"),
        }
    }
    server.stop().await;
    let db = StudyDb::open_read_only(&db).unwrap();
    assert_eq!(db.participant("P1").unwrap().unwrap().gender, gender);
    let sessions = db.sessions().unwrap();
    assert_eq!(sessions.len(), 1);
    assert_eq!(
        sessions[0].user_agent.as_deref(),
        Some(&user_agent[..2 * bait_study::driver::MAX_USER_AGENT_CHARS])
    );
    assert_eq!(
        db.count("SELECT count(*) FROM steps WHERE phi_gt IS NOT NULL")
            .unwrap(),
        0
    );
    assert_eq!(
        db.count("SELECT count(*) FROM episodes WHERE phi_gt_end IS NOT NULL")
            .unwrap(),
        0
    );
}

/// A small study served on a fresh database (in the returned folder), with participant P1
/// registered and connected.
async fn serve_with_p1(name: &str) -> (tempfile::TempDir, bait_study::server::Server, Client) {
    let tmp = common::temp_dir(name);
    let server = common::serve(
        &tmp.path().join("study.sqlite"),
        common::small_study("bait-trust", 1, 3, 40),
    )
    .await;
    let mut c = Client::connect(&server).await;
    assert!(matches!(hello(&mut c, "P1").await, ServerMsg::Welcome { .. }));
    (tmp, server, c)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_new_connection_takes_over_a_session_in_the_middle_of_an_episode() {
    // A participant whose network drops reloads the page at once: the old connection, still
    // open on the server's side, gives the session to the new one, and the episode it was
    // driving is stored as aborted and driven again from its start.
    let (tmp, server, mut old) = serve_with_p1("takeover").await;
    old.until(|m| matches!(m, ServerMsg::Ready { .. })).await;
    old.send(json!({"type": "start"})).await;
    old.until(|m| matches!(m, ServerMsg::Step { step: 2, .. })).await;
    // The old page neither closes nor reads from here on.
    let mut new = Client::connect(&server).await;
    assert!(matches!(
        hello(&mut new, "P1").await,
        ServerMsg::Welcome { resumed: true, .. }
    ));
    assert!(matches!(
        new.until(|m| matches!(m, ServerMsg::Ready { .. })).await,
        ServerMsg::Ready { block: 0, .. }
    ));
    new.send(json!({"type": "start"})).await;
    assert!(
        matches!(
            new.until(|m| matches!(m, ServerMsg::Episode { .. })).await,
            ServerMsg::Episode {
                block: 0,
                episode: 0,
                ..
            }
        ),
        "the interrupted episode is driven again"
    );
    assert!(matches!(
        new.until(|m| matches!(m, ServerMsg::Step { .. })).await,
        ServerMsg::Step { step: 0, .. }
    ));
    let ServerMsg::Refused { message } = old.until(|m| matches!(m, ServerMsg::Refused { .. })).await else {
        unreachable!()
    };
    assert!(message.contains("another tab"), "{message}");
    server.stop().await;
    let db = StudyDb::open_read_only(&tmp.path().join("study.sqlite")).unwrap();
    // The attempt the takeover cut, and the one the server's stop cut.
    assert_eq!(
        db.count("SELECT count(*) FROM episodes WHERE status = 'aborted' AND episode = 0")
            .unwrap(),
        2
    );
    assert_eq!(
        db.count("SELECT count(*) FROM sessions WHERE end_reason = 'replaced by a newer connection'")
            .unwrap(),
        1
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stopping_server_tells_the_page_how_to_go_on() {
    let (_tmp, server, mut c) = serve_with_p1("stopping").await;
    c.until(|m| matches!(m, ServerMsg::Ready { .. })).await;
    server.stop().await;
    // Once the socket only closed, and the page said the connection was lost.
    let m = c.recv().await;
    assert!(
        matches!(&m, Some(ServerMsg::Refused { message })
            if message.contains("server was stopped") && message.contains("same participant id")),
        "{m:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lagging_page_whose_inputs_arrive_for_the_last_step_is_not_stopped() {
    // Each input arrives after its step's window closed, tagged with the step before: no
    // window gets an input of its own, but the page runs. Once stopped after two windows.
    let tmp = common::temp_dir("lagging");
    let server = common::serve(&tmp.path().join("study.sqlite"), interruption_study()).await;
    let mut c = Client::connect(&server).await;
    hello(&mut c, "P1").await;
    c.until(|m| matches!(m, ServerMsg::Ready { .. })).await;
    c.send(json!({"type": "start"})).await;
    loop {
        match c.recv().await.unwrap() {
            // Tagged with the step before (the first step's with one never sent).
            ServerMsg::Step { step, .. } => input(&mut c, step.checked_sub(1).unwrap_or(usize::MAX)).await,
            ServerMsg::EpisodeEnd { .. } => break,
            ServerMsg::Episode { .. } => {}
            other => panic!("unexpected {other:?}"),
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_floods_bad_frames_and_never_reads_is_dropped() {
    // Each bad frame is answered with an error; a client that never read them once grew the
    // server's memory without bound (429 MB in 5 s) and kept its session alive.
    let (_tmp, server, c) = serve_with_p1("flood").await;
    let (mut flood, _) = tokio_tungstenite::connect_async(format!("ws://{}/ws", server.addr()))
        .await
        .unwrap();
    c.vanish().await;
    // P1's session moves to the flooding connection once the vanished one has let it go.
    loop {
        flood
            .send(Message::Text(
                json!({"type": "hello", "participant": "P1"}).to_string().into(),
            ))
            .await
            .unwrap();
        match flood.next().await {
            Some(Ok(Message::Text(t))) if t.contains("\"welcome\"") => break,
            Some(Ok(_)) => {
                drop(flood);
                tokio::time::sleep(Duration::from_millis(50)).await;
                flood = tokio_tungstenite::connect_async(format!("ws://{}/ws", server.addr()))
                    .await
                    .unwrap()
                    .0;
            }
            other => panic!("{other:?}"),
        }
    }
    // The server drops the flooding connection itself: the flood's writes fail long before
    // it has sent them all (without the bound, every frame was taken and answered, unread).
    const FRAMES: usize = 2_000_000;
    let sender = tokio::spawn(async move {
        for sent in 0..FRAMES {
            if flood.send(Message::Text("x".into())).await.is_err() {
                return sent;
            }
        }
        FRAMES
    });
    let sent = tokio::time::timeout(Duration::from_secs(120), sender)
        .await
        .expect("the flooding connection is still open after 120 s")
        .unwrap();
    assert!(
        sent < FRAMES,
        "the server took all {FRAMES} frames of a client that never reads"
    );
    // And P1 goes on from a new connection.
    let mut again = Client::connect(&server).await;
    assert!(matches!(hello(&mut again, "P1").await, ServerMsg::Welcome { .. }));
    server.stop().await;
}

/// A bot that drives the first episode and answers its end with its latent state only when
/// `report` (otherwise it goes without an answer).
async fn bot_to_first_episode_end(server: &bait_study::server::Server, report: bool) {
    let mut c = Client::connect(server).await;
    c.send(json!({"type": "hello", "participant": "bot-a", "bot": true}))
        .await;
    if c.recv().await.unwrap() == ServerMsg::NeedDemographics {
        c.send(json!({"type": "demographics", "gender": "bot", "age": 1, "av_experience": "no"}))
            .await;
    }
    let truth = json!({"phi": 0.75, "z": [0.5, 0.5], "overlay": "none"});
    loop {
        match c.recv().await.unwrap() {
            ServerMsg::Ready { .. } => c.send(json!({"type": "start"})).await,
            ServerMsg::Step { step, .. } => {
                c.send(json!({"type": "input", "step": step, "t": 0.0, "steer": 0.0, "accel": 0.2, "truth": truth}))
                    .await
            }
            ServerMsg::EpisodeEnd { .. } => {
                if report {
                    c.send(json!({"type": "episode_done", "truth": truth})).await;
                    // The next message comes once the episode is committed.
                    c.recv().await.unwrap();
                }
                return;
            }
            _ => {}
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bots_episode_is_committed_with_its_latent_state_or_driven_again() {
    // A bot's episode was committed as finished at its end, and its φ^GT written later when
    // the bot reported it: a server stopped in between kept the finished episode without it.
    let tmp = common::temp_dir("bot-truth");
    let db = tmp.path().join("study.sqlite");
    let db = db.as_path();
    let finished_with = |report: bool| async move {
        let server = common::serve(db, common::small_study("bait-trust", 2, 3, 20)).await;
        bot_to_first_episode_end(&server, report).await;
        server.stop().await;
        let db = StudyDb::open_read_only(db).unwrap();
        let count = |sql: &str| db.count(sql).unwrap();
        (
            count("SELECT count(*) FROM episodes WHERE status = 'finished'"),
            count("SELECT count(*) FROM episodes WHERE status = 'finished' AND phi_gt_end = 0.75"),
        )
    };
    // The bot goes before it answers (and the server stops): nothing is finished, and the
    // episode is driven again when the bot comes back.
    assert_eq!(finished_with(false).await, (0, 0));
    // Answered: the episode is finished with the bot's φ^GT.
    assert_eq!(finished_with(true).await, (1, 1));
}
