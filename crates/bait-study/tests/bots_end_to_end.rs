//! Bots through the real server, database and export: their records are `bait run`'s
//! records for the same trial, byte for byte; the Likert answers and the participants'
//! counterbalanced orders reach the export.

mod common;

use bait::control::ControllerKind;
use bait_lab::records::to_csv;
use bait_lab::runner::run_trial;
use bait_study::bot::{likert_rule, run_bots};
use bait_study::db::StudyDb;
use bait_study::export::export;
use std::path::Path;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bot_records_are_bait_runs_records_and_reach_the_export() {
    let tmp = common::temp_dir("e2e");
    let dir = tmp.path();
    let db = dir.join("study.sqlite");
    let study = common::small_study("bait-trust,bait-adapt", 2, 6, 100);
    let cfg = study.cfg.clone();
    let server = common::serve(&db, study).await;
    let bots = run_bots(&server.url(), 2, None).await.unwrap();
    server.stop().await;
    for b in &bots {
        assert!(b.done, "{b:?}");
        assert!(b.errors.is_empty(), "{b:?}");
        // Practice (1 episode) + 2 conditions × 2 episodes, 6 steps each.
        assert_eq!((b.episodes, b.steps), (5, 30));
    }
    let out = dir.join("export");
    let summary = export(&db, &out).unwrap();
    assert_eq!(summary.participants, 2);
    // The exported configuration loads, and its trials are the participants' numbers 0 and 1
    // (the simulation's default of 30 was written before).
    let exported =
        bait::config::Config::from_toml_str(&std::fs::read_to_string(out.join("config.toml")).unwrap())
            .unwrap();
    assert_eq!(exported.experiment.trials, 2);
    let mut expected_cfg = cfg.clone();
    expected_cfg.experiment.trials = 2;
    assert_eq!(exported.to_toml_string(), expected_cfg.to_toml_string());
    let counts: Vec<(&str, usize, usize)> = summary
        .conditions
        .iter()
        .map(|c| (c.condition.as_str(), c.episodes, c.steps))
        .collect();
    assert_eq!(counts, [("bait-trust", 4, 24), ("bait-adapt", 4, 24)]);
    for c in &summary.conditions {
        let (median, p99) = c.latency_ms.unwrap();
        assert!(median >= 0.0 && p99 >= median, "{c:?}");
    }
    for kind in [ControllerKind::BaitTrust, ControllerKind::BaitAdapt] {
        let name = kind.name();
        let mut expected_steps = Vec::new();
        let mut expected_episodes = Vec::new();
        for trial in 0..2 {
            let r = run_trial(&cfg, kind, trial).unwrap();
            expected_steps.extend(r.steps);
            expected_episodes.extend(r.episodes);
        }
        let read = |f: &str| std::fs::read(out.join(name).join(f)).unwrap();
        assert_eq!(
            String::from_utf8(read("steps.csv")).unwrap(),
            String::from_utf8(to_csv(&expected_steps, Path::new("x")).unwrap()).unwrap(),
            "{name}: steps.csv is bait run's"
        );
        assert_eq!(
            read("episodes.csv"),
            to_csv(&expected_episodes, Path::new("x")).unwrap(),
            "{name}: episodes.csv is bait run's"
        );
        // live.csv: the rest of each of those steps, as stored; s^{t+1} is the next step's
        // state, and every step of a bot had its input.
        let live = common::checked_live_rows(&db, &out, name);
        // Participant ids by number.
        let numbers = common::participant_ids(&db);
        assert_eq!(live.len(), 24, "{name}");
        for (i, l) in live.iter().enumerate() {
            assert_eq!(l.participant, numbers[l.trial], "{name}: {i}");
            assert!(l.input_samples >= 1 && l.latency_ms >= 0.0, "{name}: {l:?}");
            let next = &expected_steps[i + 1..];
            if let Some(n) = next
                .first()
                .filter(|n| n.episode == l.episode && n.step == l.step + 1)
            {
                let to = [
                    l.to_robot_x,
                    l.to_robot_y,
                    l.to_robot_theta,
                    l.to_robot_v,
                    l.to_human_x,
                    l.to_human_y,
                    l.to_human_theta,
                    l.to_human_v,
                ];
                let state = [
                    n.robot_x,
                    n.robot_y,
                    n.robot_theta,
                    n.robot_v,
                    n.human_x,
                    n.human_y,
                    n.human_theta,
                    n.human_v,
                ];
                assert_eq!(to, state, "{name}: row {i} leads to the next step's state");
            }
        }
    }
    // sessions.csv: one finished session per bot, with its user agent.
    let sessions = common::checked_sessions(&db, &out);
    let mut ends: Vec<(&str, Option<&str>, &str)> = sessions
        .iter()
        .map(|s| (s.1.as_str(), s.4.as_deref(), s.5.as_str()))
        .collect();
    // The bots of a run connect in any order.
    ends.sort();
    assert_eq!(
        ends,
        [
            ("bot-0", Some("done"), "bait study bot"),
            ("bot-1", Some("done"), "bait study bot")
        ]
    );
    assert_eq!(summary.sessions, 2);
    // Likert: 2 participants × 2 conditions × 5 rows, the bot's rule, discomfort reversed.
    let likert = std::fs::read_to_string(out.join("likert.csv")).unwrap();
    let mut lines = likert.lines();
    assert_eq!(lines.next(), Some("participant,condition,order,item,value"));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    assert_eq!(rows.len(), 20);
    let db_read = StudyDb::open_read_only(&db).unwrap();
    for p in db_read.participants().unwrap() {
        for (pos, condition) in p.conditions.iter().map(|k| k.name()).enumerate() {
            let records = bait_study::export::condition_records(&db_read, condition).unwrap();
            let mine: Vec<_> = records.episodes.iter().filter(|e| e.trial == p.number).collect();
            let merged: Vec<bool> = mine.iter().map(|e| e.merged).collect();
            let collided: Vec<bool> = mine.iter().map(|e| e.collision).collect();
            let [c, d, t, a] = likert_rule(&merged, &collided);
            let value = |item: &str| {
                rows.iter()
                    .find(|r| r[0] == p.participant && r[1] == *condition && r[3] == item)
                    .map(|r| (r[2].parse::<usize>().unwrap(), r[4].parse::<u8>().unwrap()))
                    .unwrap()
            };
            assert_eq!(value("comfort"), (pos + 1, c));
            assert_eq!(value("discomfort"), (pos + 1, d));
            assert_eq!(value("discomfort_reversed"), (pos + 1, 8 - d));
            assert_eq!(value("trust"), (pos + 1, t));
            assert_eq!(value("anticipation"), (pos + 1, a));
        }
    }
    // Participants 0 and 1 get the two orders of two conditions.
    let participants = std::fs::read_to_string(out.join("participants.csv")).unwrap();
    assert!(participants.starts_with("participant,number,gender,age,av_experience,bot,order\n"));
    let orders: Vec<&str> = participants
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap())
        .collect();
    assert_eq!(orders, ["bait-trust;bait-adapt", "bait-adapt;bait-trust"]);

    // A database edited by hand: a condition naming a path outside the export folder, and a
    // rating off the scale (whose reversal once wrapped around to 255), are refused.
    let tampered = |name: &str, sql: &str| {
        let copy = dir.join(name);
        std::fs::copy(&db, &copy).unwrap();
        let conn = rusqlite::Connection::open(&copy).unwrap();
        conn.execute_batch(sql).unwrap();
        drop(conn);
        export(&copy, &dir.join(format!("{name}-export")).join("inner"))
    };
    let err = tampered(
        "escape.sqlite",
        "UPDATE meta SET value = '../../escaped,bait-trust' WHERE key = 'conditions';",
    )
    .unwrap_err();
    assert!(
        err.is_input() && err.to_string().contains("../../escaped"),
        "{err}"
    );
    assert!(!dir.join("escaped").exists());
    let err = tampered(
        "off-scale.sqlite",
        "PRAGMA ignore_check_constraints = ON; UPDATE responses SET discomfort = 9;",
    )
    .unwrap_err();
    assert!(
        err.is_input() && err.to_string().contains("`discomfort`"),
        "{err}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_run_of_bots_adds_new_participants() {
    let tmp = common::temp_dir("bots-again");
    let db = tmp.path().join("study.sqlite");
    let server = common::serve(&db, common::small_study("scripted-merge", 1, 3, 5)).await;
    // A person took an id a bot would have had; it is left alone.
    assert!(common::scripted_person(&server, "bot-1", None).await);
    let ids = |bots: &[bait_study::bot::BotOutcome]| -> Vec<String> {
        for b in bots {
            // Practice and one episode of the condition: driven, not found done.
            assert!(
                b.done && b.errors.is_empty() && (b.episodes, b.steps) == (2, 6),
                "{b:?}"
            );
        }
        // The bots of a run register in any order.
        let mut ids: Vec<String> = bots.iter().map(|b| b.participant.clone()).collect();
        ids.sort();
        ids
    };
    let first = run_bots(&server.url(), 2, None).await.unwrap();
    assert_eq!(ids(&first), ["bot-0", "bot-2"]);
    // The same run again: two more participants (it once found bot-0 and bot-1 done and ran
    // nothing).
    let second = run_bots(&server.url(), 2, None).await.unwrap();
    assert_eq!(ids(&second), ["bot-3", "bot-4"]);
    let numbers: Vec<usize> = first.iter().chain(&second).map(|b| b.number).collect();
    assert_eq!(numbers, [1, 2, 3, 4], "in the order the server registered them");
    let seeded = run_bots(&server.url(), 1, Some(7)).await.unwrap();
    assert_eq!(ids(&seeded), ["bot-7-0"]);
    server.stop().await;
    let mut ids = common::participant_ids(&db);
    ids.sort();
    assert_eq!(ids, ["bot-0", "bot-1", "bot-2", "bot-3", "bot-4", "bot-7-0"]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn more_bots_than_the_server_serves_at_once_drive_in_turns() {
    // With one connection served at once, three bots once failed with "cannot reach the
    // study server" (503) as soon as the first held the slot.
    let tmp = common::temp_dir("bots-turns");
    let mut study = common::small_study("scripted-merge", 1, 3, 5);
    study.max_connections = 1;
    let server = common::serve(&tmp.path().join("study.sqlite"), study).await;
    let bots = run_bots(&server.url(), 3, None).await.unwrap();
    assert_eq!(bots.len(), 3);
    assert!(bots.iter().all(|b| b.done && b.errors.is_empty()), "{bots:?}");
    server.stop().await;
}
