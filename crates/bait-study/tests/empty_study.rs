//! A study no one has taken part in yet (served, then stopped) exports every CSV file with
//! its header line and no rows (`bait study analyze` once found no header in them), and
//! says that it holds no participants.

mod common;

use bait::control::ControllerKind;
use bait_lab::records::to_csv;
use bait_lab::runner::run_trial;
use bait_study::export::export;
use std::path::Path;

const CONDITIONS: [&str; 2] = ["bait-trust", "bait-adapt"];

/// The first line of `bytes`, which are CSV.
fn header(bytes: &[u8]) -> String {
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    text.lines().next().unwrap().to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_empty_study_exports_headers_and_says_it_has_no_participants() {
    let tmp = common::temp_dir("empty");
    let dir = tmp.path();
    let db = dir.join("study.sqlite");
    let study = common::small_study(&CONDITIONS.join(","), 1, 3, 20);
    let cfg = study.cfg.clone();
    common::serve(&db, study).await.stop().await;

    let out = dir.join("export");
    let summary = export(&db, &out).unwrap();
    assert_eq!(
        (summary.participants, summary.likert_rows, summary.sessions),
        (0, 0, 0)
    );
    assert_eq!(
        summary.notes(),
        ["the study holds no participants yet: every file has its header and no rows"]
    );

    // `bait run`'s header for the records, the documented one for the others.
    let trial = run_trial(&cfg, ControllerKind::BaitTrust, 0).unwrap();
    let steps = header(&to_csv(&trial.steps, Path::new("steps.csv")).unwrap());
    let episodes = header(&to_csv(&trial.episodes, Path::new("episodes.csv")).unwrap());
    let mut expected = vec![
        (
            "likert.csv".to_string(),
            "participant,condition,order,item,value".to_string(),
        ),
        (
            "comments.csv".into(),
            "participant,condition,order,comment".into(),
        ),
        (
            "participants.csv".into(),
            "participant,number,gender,age,av_experience,bot,order".into(),
        ),
        ("sessions.csv".into(), common::SESSIONS_HEADER.into()),
    ];
    for condition in CONDITIONS {
        expected.push((format!("{condition}/steps.csv"), steps.clone()));
        expected.push((format!("{condition}/episodes.csv"), episodes.clone()));
        expected.push((format!("{condition}/live.csv"), common::LIVE_HEADER.into()));
    }
    for (file, header) in expected {
        let written = std::fs::read_to_string(out.join(&file)).unwrap();
        assert_eq!(written, format!("{header}\n"), "{file}: the header line alone");
    }

    // A study with participants has nothing to note.
    let one = common::small_study(CONDITIONS[0], 1, 3, 20);
    let db = dir.join("one.sqlite");
    let server = common::serve(&db, one).await;
    assert!(common::scripted_person(&server, "P01", None).await);
    server.stop().await;
    let summary = export(&db, &dir.join("one-export")).unwrap();
    assert_eq!(summary.participants, 1);
    assert!(summary.notes().is_empty(), "{:?}", summary.notes());
}
