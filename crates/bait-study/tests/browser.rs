//! The study page in real headless Chromium (Debian's `chromium`, driven over the DevTools
//! protocol): a short protocol (practice, 2 conditions × 2 episodes, `--step-ms` 50) driven
//! once with keyboard events and once with a stubbed `navigator.getGamepads` injected before
//! the page loads (calibrated on the page's calibration screen first); the demographics and
//! Likert forms are filled in the page; what reached
//! the database is checked, and a screenshot of the driving view is saved to
//! `target/study-screenshot.png`. The keyboard participant hides the page once in the middle
//! of a condition's episode: the episode is stopped, and driven again after Start. A page
//! opened while a server serves its most connections shows the server's reason. Each
//! participant clicks Continue twice at once (one session, no refusal as a second tab) and
//! first submits the demographics without an age (refused on the page).

mod common;

use bait::control::ControllerKind;
use bait_study::db::StudyDb;
use chromiumoxide::browser::{Browser, BrowserConfig};
use chromiumoxide::cdp::browser_protocol::input::{DispatchKeyEventParams, DispatchKeyEventType};
use chromiumoxide::cdp::browser_protocol::page::AddScriptToEvaluateOnNewDocumentParams;
use chromiumoxide::page::ScreenshotParams;
use chromiumoxide::Page;
use futures_util::StreamExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const CHROMIUM: &str = "/usr/bin/chromium";
const STEPS: usize = 6;

/// A gamepad whose axes the test sets in `window.__axes`: the wheel on axis 0, the throttle
/// on axis 1 and the brake on axis 2 (not the page's default layout, so only a calibration
/// makes it drive right), pedals reading +1 at rest and −1 pressed.
const GAMEPAD_STUB: &str = r#"
window.__axes = [0.0, 1.0, 1.0, 0.0];
Object.defineProperty(navigator, "getGamepads", {
  configurable: true,
  value: () => [{ id: "Stub wheel", index: 0, connected: true, mapping: "",
                  timestamp: performance.now(), axes: window.__axes.slice(), buttons: [] }],
});
"#;

/// Sets the stub's axes and waits until the calibration screen has shown them (so its poll
/// has seen them).
async fn set_axes(page: &Page, axes: &str) {
    page.evaluate(format!("window.__axes = {axes}")).await.unwrap();
    let shown = "document.getElementById('axes').textContent === gamepad().id + '\\n' + \
                 window.__axes.map((v, i) => `axis ${i}: ${v.toFixed(3)}`).join('\\n')";
    let until = Instant::now() + Duration::from_secs(5);
    while !eval_bool(page, shown).await {
        assert!(
            Instant::now() < until,
            "the calibration screen never showed the axes {axes}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

async fn click(page: &Page, selector: &str) {
    page.find_element(selector).await.unwrap().click().await.unwrap();
}

/// Clicks the field `selector` and types `text` into it.
async fn type_into(page: &Page, selector: &str, text: &str) {
    page.find_element(selector)
        .await
        .unwrap()
        .click()
        .await
        .unwrap()
        .type_str(text)
        .await
        .unwrap();
}

/// Clicks the calibration's Next button and waits for the stage it leads to.
async fn cal_next(page: &Page, stage: u32) {
    click(page, "#cal-next").await;
    let until = Instant::now() + Duration::from_secs(5);
    while !eval_bool(page, &format!("cal.stage === {stage}")).await {
        assert!(
            Instant::now() < until,
            "the calibration never reached stage {stage}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// The calibration screen: wheel to both stops, pedals released, throttle, brake.
async fn calibrate(page: &Page) {
    click(page, "#calibrate-open").await;
    wait_screen(page, "calibration").await;
    set_axes(page, "[0.0, 1.0, 1.0, 0.0]").await;
    cal_next(page, 1).await;
    set_axes(page, "[-1.0, 1.0, 1.0, 0.0]").await;
    set_axes(page, "[1.0, 1.0, 1.0, 0.0]").await;
    cal_next(page, 2).await;
    set_axes(page, "[0.0, 1.0, 1.0, 0.0]").await;
    cal_next(page, 3).await;
    set_axes(page, "[0.0, -1.0, 1.0, 0.0]").await;
    cal_next(page, 4).await;
    set_axes(page, "[0.0, 1.0, -1.0, 0.0]").await;
    cal_next(page, 0).await;
    let pad = eval_string(page, "JSON.stringify([pad.steerAxis, pad.throttleAxis, pad.brakeAxis, pad.steerMin, pad.steerMax, pad.throttleRest, pad.throttleFull, pad.brakeRest, pad.brakeFull])").await;
    assert_eq!(
        pad, "[0,1,2,-1,1,1,-1,1,-1]",
        "the calibration found the axes and their ranges"
    );
    click(page, "#cal-done").await;
    wait_screen(page, "ready").await;
    // Now the wheel turned right to 0.6, the throttle pressed, the brake released.
    page.evaluate("window.__axes = [0.6, -1.0, 1.0, 0.0]")
        .await
        .unwrap();
}

/// How the participant drives.
#[derive(Clone, Copy, PartialEq)]
enum Input {
    /// Arrow keys.
    Keyboard,
    /// The stubbed gamepad, calibrated first.
    Gamepad,
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .map(|s| {
            s.lines()
                .any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(1) == Some("0"))
        })
        .unwrap_or(false)
}

async fn eval_bool(page: &Page, js: &str) -> bool {
    page.evaluate(js)
        .await
        .ok()
        .and_then(|r| r.into_value::<bool>().ok())
        .unwrap_or(false)
}

async fn eval_string(page: &Page, js: &str) -> String {
    page.evaluate(js).await.unwrap().into_value::<String>().unwrap()
}

async fn screen(page: &Page) -> String {
    eval_string(
        page,
        "document.querySelector('.screen.on') ? document.querySelector('.screen.on').id : ''",
    )
    .await
}

async fn wait_screen(page: &Page, id: &str) {
    let until = Instant::now() + Duration::from_secs(20);
    while screen(page).await != id {
        assert!(
            Instant::now() < until,
            "the page never showed `{id}` (on `{}`)",
            screen(page).await
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

async fn key_down(page: &Page, key: &str, code: i64) {
    page.execute(
        DispatchKeyEventParams::builder()
            .r#type(DispatchKeyEventType::KeyDown)
            .key(key)
            .code(key)
            .windows_virtual_key_code(code)
            .build()
            .unwrap(),
    )
    .await
    .unwrap();
}

/// How a participant leaves the page once, at step 2 of the first condition's first episode.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Leave {
    /// The page reads as hidden, as a switch of tabs makes it.
    Hide,
    /// The window loses the focus, as a click on another window makes it.
    Unfocus,
}

/// Makes the page read as hidden (`hidden`) or visible again, as a switch of tabs does.
async fn set_hidden(page: &Page, hidden: bool) {
    let state = if hidden { "hidden" } else { "visible" };
    page.evaluate(format!(
        "Object.defineProperty(document, 'visibilityState', {{ configurable: true, get: () => '{state}' }}); \
         document.dispatchEvent(new Event('visibilitychange'))"
    ))
    .await
    .unwrap();
}

/// Drives the whole protocol in the page as participant `id`; Likert answers per block are
/// `answers[block - 1]`; saves a screenshot of the driving view when asked. With the
/// keyboard, the throttle and left steering are held down from the first screen with the
/// Start button on; the gamepad is calibrated there. With `leave`, the participant leaves the
/// page at step 2 of the first condition's first episode ([`Leave`]), and it must come back on
/// the Start screen saying that the episode was stopped, and why; with `Leave::Unfocus`, the
/// window then reads as unfocused when the episode is begun again, which stops it once more.
async fn participant(
    page: &Page,
    url: &str,
    id: &str,
    answers: &[[u8; 4]],
    screenshot: Option<&Path>,
    input: Input,
    leave: Option<Leave>,
) {
    let mut set_up = false;
    // Interruptions made and shown on the Start screen so far.
    let (mut left, mut stops_made, mut stops_shown) = (false, 0, 0);
    page.goto(url).await.unwrap();
    type_into(page, "#participant", id).await;
    // A second click once the first socket has opened and said hello, before the server's
    // answer: one socket (a second would take the session over from the first), not a
    // refusal as a second tab shown over the live one. The page's sockets are counted as
    // they are made.
    let sockets = eval_string(
        page,
        "(async () => { let made = 0; const Socket = window.WebSocket; \
         window.WebSocket = class extends Socket { constructor(...a) { super(...a); made++; } }; \
         const b = document.getElementById('connect'); b.click(); \
         while (app.ws.readyState !== WebSocket.OPEN) await new Promise(r => setTimeout(r, 1)); \
         b.click(); await new Promise(r => setTimeout(r, 50)); \
         window.WebSocket = Socket; return String(made); })()",
    )
    .await;
    assert_eq!(sockets, "1", "{id}: sockets made by two clicks of Connect");
    wait_screen(page, "demographics").await;
    type_into(page, "#gender", "female").await;
    page.evaluate("document.getElementById('av').value = 'yes'")
        .await
        .unwrap();
    // An empty age is refused on the page (it once went to the server as 0).
    click(page, "#demo-submit").await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(screen(page).await, "demographics");
    assert!(
        eval_string(page, "document.getElementById('error-bar').textContent")
            .await
            .contains("age"),
        "the page says what is missing"
    );
    type_into(page, "#age", "29").await;
    page.evaluate("document.getElementById('av').value = 'yes'")
        .await
        .unwrap();
    page.find_element("#demo-submit")
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let mut shot_taken = screenshot.is_none();
    let until = Instant::now() + Duration::from_secs(90);
    loop {
        assert!(Instant::now() < until, "the protocol did not finish");
        match screen(page).await.as_str() {
            "ready" => {
                if stops_shown < stops_made {
                    let title = eval_string(page, "document.getElementById('ready-title').textContent").await;
                    let text = eval_string(page, "document.getElementById('ready-text').textContent").await;
                    assert_eq!(title, "Vehicle A: episode 1 stopped");
                    let why = match leave {
                        Some(Leave::Hide) => "the page was hidden",
                        _ => "the window lost the focus",
                    };
                    assert!(text.contains(why), "{text}");
                    stops_shown += 1;
                    match (leave, stops_shown) {
                        (Some(Leave::Hide), _) => set_hidden(page, false).await,
                        // The window loses the focus after Start, before the episode begins
                        // (a click elsewhere while the session is rebuilt): stopped again.
                        (_, 1) => {
                            page.evaluate("document.hasFocus = () => false").await.unwrap();
                            stops_made += 1;
                        }
                        _ => {
                            page.evaluate("delete document.hasFocus").await.unwrap();
                        }
                    }
                }
                if input == Input::Gamepad && !set_up {
                    calibrate(page).await;
                }
                if input == Input::Keyboard && !set_up {
                    key_down(page, "ArrowUp", 38).await;
                    key_down(page, "ArrowLeft", 37).await;
                    // The keys are smoothed: steering and pedal ramp up to full, through
                    // values in between.
                    let (mut between, until) = (false, Instant::now() + Duration::from_secs(5));
                    loop {
                        let steer = eval_string(page, "String(keyboard.steer)")
                            .await
                            .parse::<f64>()
                            .unwrap();
                        let pedal = eval_string(page, "String(keyboard.pedal)")
                            .await
                            .parse::<f64>()
                            .unwrap();
                        between |= steer > 0.0 && steer < 1.0;
                        if steer == 1.0 && pedal == 1.0 {
                            break;
                        }
                        assert!(
                            Instant::now() < until,
                            "the keyboard input never reached full ({steer}, {pedal})"
                        );
                        tokio::time::sleep(Duration::from_millis(5)).await;
                    }
                    assert!(between, "the keyboard steering is smoothed");
                }
                set_up = true;
                page.find_element("#start").await.unwrap().click().await.unwrap();
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            "drive" => {
                let text = eval_string(page, "document.body.innerText").await;
                assert!(
                    !text.contains("bait"),
                    "controller names never reach the page: {text}"
                );
                if let Some(how) = leave.filter(|_| !left) {
                    if eval_bool(page, "app.driving && app.step >= 2 && app.label === 'Vehicle A'").await {
                        match how {
                            Leave::Hide => set_hidden(page, true).await,
                            Leave::Unfocus => {
                                page.evaluate("window.dispatchEvent(new Event('blur'))")
                                    .await
                                    .unwrap();
                            }
                        }
                        left = true;
                        stops_made = 1;
                    }
                }
                if !shot_taken
                    && eval_bool(page, "app.driving && app.step >= 3 && app.label !== 'Practice'").await
                {
                    let png = page
                        .screenshot(ScreenshotParams::builder().build())
                        .await
                        .unwrap();
                    std::fs::write(screenshot.unwrap(), png).unwrap();
                    shot_taken = true;
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            "likert" => {
                let title = eval_string(page, "document.getElementById('likert-title').textContent").await;
                let block = if title.contains("Vehicle A") { 1 } else { 2 };
                let items = eval_string(page, "document.getElementById('likert-items').innerText").await;
                assert!(
                    items.contains("I felt comfortable driving alongside this autonomous vehicle (AV)"),
                    "{items}"
                );
                assert!(
                    items.contains("I could anticipate what AV was going to do next"),
                    "{items}"
                );
                for (item, value) in ["comfort", "discomfort", "trust", "anticipation"]
                    .iter()
                    .zip(answers[block - 1])
                {
                    page.find_element(format!("input[name=\"{item}\"][value=\"{value}\"]"))
                        .await
                        .unwrap()
                        .click()
                        .await
                        .unwrap();
                }
                page.find_element("#comment")
                    .await
                    .unwrap()
                    .click()
                    .await
                    .unwrap()
                    .type_str(&format!("block {block}"))
                    .await
                    .unwrap();
                page.find_element("#likert-submit")
                    .await
                    .unwrap()
                    .click()
                    .await
                    .unwrap();
                let until = Instant::now() + Duration::from_secs(10);
                while screen(page).await == "likert" {
                    assert!(Instant::now() < until, "the Likert form was not accepted");
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
            }
            "break" => {
                page.find_element("#break-continue")
                    .await
                    .unwrap()
                    .click()
                    .await
                    .unwrap();
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            "done" => break,
            "refused" => panic!(
                "{}",
                eval_string(page, "document.getElementById('refused-message').textContent").await
            ),
            _ => tokio::time::sleep(Duration::from_millis(20)).await,
        }
    }
    assert!(shot_taken);
    let expected = match leave {
        None => 0,
        Some(Leave::Hide) => 1,
        Some(Leave::Unfocus) => 2,
    };
    assert_eq!(stops_shown, expected, "the left page's episodes were stopped");
}

/// (input_steer, input_accel) of every step a participant drove in the conditions, from
/// the export's `live.csv` (checked against the database), to 1e-9.
fn inputs(db: &Path, out: &Path, id: &str) -> Vec<(f64, f64)> {
    let fixed = |v: f64| (v * 1e9).trunc() / 1e9;
    let out: Vec<(f64, f64)> = ["bait-trust", "bait-adapt"]
        .into_iter()
        .flat_map(|condition| common::checked_live_rows(db, out, condition))
        .filter(|l| l.participant == id)
        .map(|l| (fixed(l.input_steer), fixed(l.input_accel)))
        .collect();
    assert_eq!(
        out.len(),
        2 * 2 * STEPS,
        "{id}: every step of 2 conditions × 2 episodes exported once"
    );
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_runs_the_protocol_in_chromium_with_a_keyboard_and_a_gamepad() {
    assert!(
        Path::new(CHROMIUM).exists(),
        "{CHROMIUM} is missing: apt-get install -y chromium (.ci/run installs it)"
    );
    let tmp = common::temp_dir("browser");
    let dir = tmp.path();
    let db_path = dir.join("study.sqlite");
    let server = common::serve(
        &db_path,
        common::small_study("bait-trust,bait-adapt", 2, STEPS, 50),
    )
    .await;
    let url = server.url();

    let profile = dir.join("profile");
    let mut config = BrowserConfig::builder()
        .chrome_executable(CHROMIUM)
        .user_data_dir(&profile)
        .window_size(1280, 800)
        .viewport(None)
        .args([
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ]);
    if is_root() {
        config = config.no_sandbox();
    }
    let (mut browser, mut handler) = Browser::launch(config.build().unwrap()).await.unwrap();
    let events = tokio::spawn(async move { while handler.next().await.is_some() {} });

    // Keyboard: throttle and left steering held from the start.
    let page = browser.new_page("about:blank").await.unwrap();
    let shot = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/study-screenshot.png");
    participant(
        &page,
        &url,
        "K1",
        &[[6, 2, 5, 3], [2, 6, 3, 5]],
        Some(&shot),
        Input::Keyboard,
        Some(Leave::Hide),
    )
    .await;
    page.close().await.unwrap();

    // Gamepad, stubbed before the page loads.
    let page = browser.new_page("about:blank").await.unwrap();
    page.execute(AddScriptToEvaluateOnNewDocumentParams::new(GAMEPAD_STUB))
        .await
        .unwrap();
    participant(
        &page,
        &url,
        "G1",
        &[[7, 1, 7, 7], [1, 7, 1, 1]],
        None,
        Input::Gamepad,
        Some(Leave::Unfocus),
    )
    .await;
    assert!(
        eval_string(&page, "document.getElementById('device-status').textContent")
            .await
            .contains("Stub wheel")
    );
    page.close().await.unwrap();

    // A server serving its one connection: the page says why it cannot go on, instead of
    // telling of a lost connection.
    let mut busy_study = common::small_study("bait-trust", 1, STEPS, 50);
    busy_study.max_connections = 1;
    let busy_server = common::serve(&dir.join("busy.sqlite"), busy_study).await;
    let held = common::Client::connect(&busy_server).await;
    let page = browser.new_page("about:blank").await.unwrap();
    page.goto(busy_server.url()).await.unwrap();
    type_into(&page, "#participant", "B1").await;
    click(&page, "#connect").await;
    wait_screen(&page, "refused").await;
    assert_eq!(
        eval_string(&page, "document.getElementById('refused-message').textContent").await,
        bait_study::server::BUSY_MESSAGE
    );
    page.close().await.unwrap();
    held.vanish().await;
    busy_server.stop().await;

    browser.close().await.unwrap();
    let _ = browser.wait().await;
    events.abort();
    server.stop().await;

    let out = dir.join("export");
    bait_study::export::export(&db_path, &out).unwrap();
    let db = StudyDb::open_read_only(&db_path).unwrap();
    let k1 = db.participant("K1").unwrap().unwrap();
    assert_eq!(
        (k1.gender.as_str(), k1.age, k1.av_experience.as_str()),
        ("female", 29, "yes")
    );
    let g1 = db.participant("G1").unwrap().unwrap();
    assert_eq!(
        k1.conditions,
        [ControllerKind::BaitTrust, ControllerKind::BaitAdapt]
    );
    assert_eq!(
        g1.conditions,
        [ControllerKind::BaitAdapt, ControllerKind::BaitTrust],
        "the second participant gets the other order"
    );
    let responses = db.responses().unwrap();
    let values: Vec<(&str, usize, &str, [u8; 4], &str)> = responses
        .iter()
        .map(|r| {
            (
                r.participant.as_str(),
                r.block,
                r.controller.as_str(),
                r.values,
                r.comment.as_str(),
            )
        })
        .collect();
    assert_eq!(
        values,
        [
            ("K1", 1, "bait-trust", [6, 2, 5, 3], "block 1"),
            ("K1", 2, "bait-adapt", [2, 6, 3, 5], "block 2"),
            ("G1", 1, "bait-adapt", [7, 1, 7, 7], "block 1"),
            ("G1", 2, "bait-trust", [1, 7, 1, 1], "block 2"),
        ]
    );
    // K1's hidden episode and G1's two unfocused attempts (the window lost the focus while
    // driving, then before the episode began) were dropped (their steps kept apart as aborted
    // attempts) and driven again, and no other episode of either was interrupted.
    let aborted = |id: &str| {
        db.count(&format!(
            "SELECT count(*) FROM episodes WHERE participant = '{id}' AND status = 'aborted'"
        ))
        .unwrap()
    };
    assert_eq!((aborted("K1"), aborted("G1")), (1, 2));
    // The keyboard held up and left: full throttle, full left steering in every step.
    for (steer, accel) in inputs(&db_path, &out, "K1") {
        assert_eq!((steer, accel), (0.5, 0.5));
    }
    // The calibrated wheel at 0.6 to the right and the throttle pressed: δ = −0.6·0.5 rad,
    // u = 0.5.
    for (steer, accel) in inputs(&db_path, &out, "G1") {
        assert_eq!((steer, accel), (-0.3, 0.5));
    }
    // Every session reached sessions.csv with the browser's user agent and how it ended.
    let sessions = common::checked_sessions(&db_path, &out);
    assert!(!sessions.is_empty());
    for s in &sessions {
        assert!(s.5.contains("Chrome"), "{s:?}");
        assert!(s.3.is_some() && s.4.is_some(), "{s:?}");
        // The double click of Connect opened one socket: no session was taken over by a
        // second one of the same page.
        assert!(
            !s.4.as_deref().is_some_and(|r| r.starts_with("replaced")),
            "{s:?}"
        );
    }
    for id in ["K1", "G1"] {
        assert!(
            sessions
                .iter()
                .any(|s| s.1 == id && s.4.as_deref() == Some("done")),
            "{id}: {sessions:?}"
        );
    }
    assert!(
        std::fs::metadata(&shot).unwrap().len() > 10_000,
        "a real screenshot"
    );
    // The browser is gone, so its profile can be removed.
    tmp.close().unwrap();
}
