//! Resume: a participant whose client vanished mid-episode, or whose server was stopped
//! mid-episode, goes on at the first unfinished episode with the filter and controller
//! restored by replaying the log, so the exported records are those of an uninterrupted
//! session, with no duplicated or lost step.

mod common;

use bait_study::db::StudyDb;
use bait_study::export::export;

const CONDITIONS: &str = "bait-adapt,bait-infl";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_interrupted_participant_resumes_with_the_state_restored() {
    let tmp = common::temp_dir("resume");
    let dir = tmp.path();
    let study = || common::small_study(CONDITIONS, 2, 5, 30);

    // Uninterrupted.
    let db_a = dir.join("a.sqlite");
    let server = common::serve(&db_a, study()).await;
    assert!(common::scripted_person(&server, "P01", None).await);
    server.stop().await;

    // The client vanishes in block 1, episode 1, step 2; then the server is stopped in
    // block 2, episode 0, step 3 and started again.
    let db_b = dir.join("b.sqlite");
    let server = common::serve(&db_b, study()).await;
    assert!(!common::scripted_person(&server, "P01", Some((1, 1, 2))).await);
    // Wait until the server has noticed and released the participant.
    let mut c = common::Client::connect(&server).await;
    let welcome = loop {
        let m = common::hello(&mut c, "P01").await;
        if !matches!(m, bait_study::protocol::ServerMsg::Refused { .. }) {
            break m;
        }
        c = common::Client::connect(&server).await;
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    };
    let bait_study::protocol::ServerMsg::Welcome {
        resumed,
        block,
        episode,
        ..
    } = welcome
    else {
        panic!("{welcome:?}")
    };
    assert!(resumed);
    assert_eq!((block, episode), (1, 1), "goes on at the unfinished episode");
    c.vanish().await;
    tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    let stopper = {
        let server = common::serve_again_after(server, &db_b, study(), (2, 0, 3)).await;
        server
    };
    assert!(common::scripted_person(&stopper, "P01", None).await);
    stopper.stop().await;

    let (out_a, out_b) = (dir.join("out-a"), dir.join("out-b"));
    export(&db_a, &out_a).unwrap();
    export(&db_b, &out_b).unwrap();
    for condition in CONDITIONS.split(',') {
        for file in ["episodes.csv", "steps.csv"] {
            let a = std::fs::read_to_string(out_a.join(condition).join(file)).unwrap();
            let b = std::fs::read_to_string(out_b.join(condition).join(file)).unwrap();
            assert_eq!(
                a, b,
                "{condition}/{file}: the resumed session's records are the uninterrupted ones"
            );
            if file == "steps.csv" {
                assert_eq!(
                    a.lines().count(),
                    1 + 2 * 5,
                    "{condition}: 2 episodes × 5 steps, once each"
                );
            }
        }
    }
    for condition in CONDITIONS.split(',') {
        // The resumed session's live rows are the stored steps of its finished episodes (its
        // aborted attempts' steps stay out), at the steps of steps.csv.
        for (db, out) in [(&db_a, &out_a), (&db_b, &out_b)] {
            let live = common::checked_live_rows(db, out, condition);
            assert_eq!(live.len(), 2 * 5, "{condition}");
        }
    }
    // Every session, each with how it ended: the uninterrupted participant's one, and the
    // interrupted one's four.
    let reasons = |db, out| -> Vec<Option<String>> {
        common::checked_sessions(db, out)
            .into_iter()
            .map(|s| s.4)
            .collect()
    };
    assert_eq!(reasons(&db_a, &out_a), [Some("done".to_string())]);
    let reason = |r: &str| Some(r.to_string());
    assert_eq!(
        reasons(&db_b, &out_b),
        [
            reason("client vanished"),
            reason("client vanished"),
            reason("server stopped"),
            reason("done")
        ]
    );
    for file in ["likert.csv", "participants.csv"] {
        assert_eq!(
            std::fs::read(out_a.join(file)).unwrap(),
            std::fs::read(out_b.join(file)).unwrap(),
            "{file}"
        );
    }
    // The interrupted attempts stay in the database, marked aborted, outside the export.
    let db = StudyDb::open_read_only(&db_b).unwrap();
    assert_eq!(
        db.count("SELECT count(*) FROM episodes WHERE status = 'aborted'")
            .unwrap(),
        2
    );
    assert!(db.count("SELECT count(*) FROM steps").unwrap() > 1 + 2 * 2 * 5);
    assert_eq!(db.count("SELECT count(*) FROM sessions").unwrap(), 4);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_participant_who_left_at_the_questions_goes_on_at_them() {
    // Once the page showed a Start screen for a block with nothing left to drive, and the
    // server replayed the whole block before it asked the questions.
    use bait_study::protocol::ServerMsg;
    let tmp = common::temp_dir("resume-likert");
    let db = tmp.path().join("study.sqlite");
    let server = common::serve(&db, common::small_study(CONDITIONS, 2, 5, 30)).await;
    let mut c = common::Client::connect(&server).await;
    common::hello(&mut c, "P01").await;
    loop {
        match c.recv().await.expect("open") {
            ServerMsg::Ready { .. } | ServerMsg::Break { .. } => {
                c.send(serde_json::json!({"type": "start"})).await
            }
            ServerMsg::Step { step, .. } => {
                c.send(
                    serde_json::json!({"type": "input", "step": step, "t": 0.0, "steer": 0.0, "accel": 0.3}),
                )
                .await
            }
            ServerMsg::EpisodeEnd { .. } => c.send(serde_json::json!({"type": "episode_done"})).await,
            ServerMsg::Likert { block: 1, .. } => break,
            ServerMsg::Episode { .. } => {}
            other => panic!("unexpected {other:?}"),
        }
    }
    c.vanish().await;
    let mut c = common::Client::connect(&server).await;
    assert!(matches!(
        common::hello(&mut c, "P01").await,
        ServerMsg::Welcome {
            resumed: true,
            block: 1,
            episode: 2,
            ..
        }
    ));
    assert!(
        matches!(c.recv().await.unwrap(), ServerMsg::Likert { block: 1, .. }),
        "the questions of block 1 come first"
    );
    c.send(
        serde_json::json!({"type": "likert", "comfort": 5, "discomfort": 3, "trust": 6, "anticipation": 2}),
    )
    .await;
    assert!(matches!(c.recv().await.unwrap(), ServerMsg::Break { .. }));
    c.vanish().await;
    server.stop().await;
    let db = StudyDb::open_read_only(&db).unwrap();
    assert_eq!(db.count("SELECT count(*) FROM responses").unwrap(), 1);
    assert_eq!(
        db.count("SELECT count(*) FROM episodes WHERE block = 1 AND status = 'finished'")
            .unwrap(),
        2,
        "nothing of block 1 was driven again"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_participant_registered_under_an_id_of_the_old_rule_may_come_back_but_no_new_one() {
    use bait_study::protocol::ServerMsg;
    let tmp = common::temp_dir("old-id");
    let db = tmp.path().join("study.sqlite");
    let study = common::small_study(CONDITIONS, 1, 3, 20);
    // Registered before ids had to begin with a letter or a digit.
    StudyDb::open(&db, &study.description())
        .unwrap()
        .register("-P07", "f", 30, "none", false, |_| {
            vec!["bait-adapt".into(), "bait-infl".into()]
        })
        .unwrap();
    let server = common::serve(&db, study).await;
    let mut c = common::Client::connect(&server).await;
    match common::hello(&mut c, "-P07").await {
        ServerMsg::Welcome {
            participant, number, ..
        } => assert_eq!((participant.as_str(), number), ("-P07", 0)),
        other => panic!("the registered participant is let in: {other:?}"),
    }
    c.vanish().await;
    let mut c = common::Client::connect(&server).await;
    match common::hello(&mut c, "-P08").await {
        ServerMsg::Error { message } => assert!(
            message.contains("beginning with a letter or a digit"),
            "{message}"
        ),
        other => panic!("a new id of the old rule is refused: {other:?}"),
    }
    c.vanish().await;
    server.stop().await;
    let db = StudyDb::open_read_only(&db).unwrap();
    assert!(db.participant("-P08").unwrap().is_none());
}
