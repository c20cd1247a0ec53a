//! The websocket protocol between the study page (or a bot) and the server: JSON text
//! frames, one message each, tagged by `type`.
//!
//! The server leads; the client answers:
//!
//! | server → client | client → server |
//! |---|---|
//! | | `hello` {participant, bot?, user_agent?, fresh?} |
//! | `need_demographics` (a new participant) | `demographics` {gender, age, av_experience} |
//! | `welcome` {number, resumed, world, plan, …} | |
//! | `ready` {label, …} (a condition is about to begin) | `start` |
//! | `episode` {countdown_ms, state, …} | |
//! | `step` {step, state, robot_control, …} every Δt | `input` {step, t, steer, accel} any number of times |
//! | | `hidden` (the page was hidden while it showed the road) |
//! | | `unfocused` (the window lost the focus while it showed the road) |
//! | `interrupted` {block, episode, message} (the episode is dropped) | `start` |
//! | `episode_end` {lane_progress, merged, collision} | `episode_done` {truth?} |
//! | `likert` {items} | `likert` {comfort, discomfort, trust, anticipation, comment?} |
//! | `break` {next_label} | `start` |
//! | `done` | |
//! | `refused` {message} (then the socket closes), `error` {message} | |
//!
//! An episode is interrupted when the page says `hidden` or `unfocused` during its countdown
//! or its steps (the participant switched tabs, or clicked or brought up another window: the
//! page no longer had the keyboard, and the episode was not driven), or when no input
//! arrives for `max_missed_steps` step windows in a row (a page that stopped running while
//! its socket stays open). Its steps are dropped (the episode is stored as aborted), and after
//! `start` it is driven again from its start, the controller restored to where the episode
//! began.
//!
//! A bot may say `fresh: true`: `participant` is then a prefix (`bot-`), and the server makes
//! the participant a new one, the prefix followed by the smallest number that gives an id not
//! yet in the database nor connected (`bot-0`, `bot-1`, …); `welcome` tells the id.
//!
//! Inputs are physical: steering δ (rad, positive to the left) and acceleration u (m/s²),
//! with `t` the time (ms) since the client received the step's `step` message. Conditions are
//! shown as neutral labels ("Vehicle A", …); only a client that says `bot: true` is told the
//! controller names and the configuration (so a simulated participant can seed itself as
//! `bait run` does).

use bait::human::simulated::Overlay;
use bait::human::GroundTruth;
use bait::sim::{Control, JointState};
use serde::{Deserialize, Serialize};

/// The most characters of a Likert comment that are stored (the page's text box takes no
/// more: `maxlength` in `index.html`).
pub const MAX_COMMENT_CHARS: usize = 4000;

/// Largest accepted message (bytes); larger frames are refused without being parsed. The
/// largest valid message, a Likert answer with a comment of [`MAX_COMMENT_CHARS`] characters,
/// fits: each character takes at most 6 bytes in JSON (a `\u` escape), so 24 000 bytes and the
/// message's fields.
pub const MAX_MESSAGE_BYTES: usize = 32 * 1024;

/// The four Likert items of paper §VI, in order: (id, wording). The ids are the analysis'
/// ([`bait_lab::study::LIKERT_ITEMS`]), which reads them back from the export.
pub const LIKERT_ITEMS: [(&str, &str); 4] = [
    (
        ITEM_IDS[0],
        "I felt comfortable driving alongside this autonomous vehicle (AV)",
    ),
    (
        ITEM_IDS[1],
        "Interacting with this AV made me feel tense or uneasy",
    ),
    (
        ITEM_IDS[2],
        "I trusted this AV to behave safely during our interactions",
    ),
    (ITEM_IDS[3], "I could anticipate what AV was going to do next"),
];

const ITEM_IDS: [&str; 4] = bait_lab::study::LIKERT_ITEMS;

/// A simulated participant's latent state, as a bot reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthMsg {
    /// φ^GT.
    pub phi: f64,
    /// z^GT (progress, safety).
    pub z: [f64; 2],
    /// `none`, `cautious` or `spike`.
    pub overlay: String,
}

/// The largest |z| a bot's ground truth may report: far beyond any strategy weight, and small
/// enough that the analysis' squares and products of z stay finite.
pub const MAX_TRUTH_Z: f64 = 1e6;

impl TruthMsg {
    /// The message of a ground truth.
    pub fn of(t: &GroundTruth) -> Self {
        Self {
            phi: t.phi,
            z: t.z,
            overlay: match t.overlay {
                Overlay::None => "none",
                Overlay::Cautious => "cautious",
                Overlay::Spike => "spike",
            }
            .to_string(),
        }
    }

    /// The ground truth it carries, when it is a belief φ ∈ [0, 1] with finite weights z of
    /// magnitude at most [`MAX_TRUTH_Z`] and names a known overlay.
    pub fn to_truth(&self) -> Option<GroundTruth> {
        let overlay = match self.overlay.as_str() {
            "none" => Overlay::None,
            "cautious" => Overlay::Cautious,
            "spike" => Overlay::Spike,
            _ => return None,
        };
        let z_ok = self.z.iter().all(|z| z.abs() <= MAX_TRUTH_Z);
        ((0.0..=1.0).contains(&self.phi) && z_ok).then_some(GroundTruth {
            phi: self.phi,
            z: self.z,
            overlay,
        })
    }
}

/// A message from the page or a bot.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClientMsg {
    /// Opens the participant's session.
    Hello {
        /// The participant id typed by the experimenter.
        participant: String,
        /// A simulated participant (told the controller names).
        #[serde(default)]
        bot: bool,
        /// The browser's user agent, for the sessions table.
        #[serde(default)]
        user_agent: Option<String>,
        /// A bot asking to be a new participant: `participant` is the prefix of its id, which
        /// the server completes with the first number not yet taken (1 to 44 of the id's
        /// characters, the last no digit).
        #[serde(default)]
        fresh: bool,
    },
    /// Demographics of a new participant.
    Demographics {
        /// Gender, as the participant describes it.
        gender: String,
        /// Age in years.
        age: f64,
        /// Prior experience riding in or driving alongside autonomous vehicles (`yes`/`no`).
        av_experience: String,
    },
    /// Ready: begin the condition (after `ready`) or leave the break.
    Start,
    /// The driver's input at time `t` (ms since the step's `step` message arrived).
    Input {
        /// The step the input belongs to.
        step: usize,
        /// Offset within the step (ms); missing or not finite: the time it arrived.
        #[serde(default)]
        t: Option<f64>,
        /// Steering δ (rad); null (a NaN in JavaScript) counts as invalid.
        steer: Option<f64>,
        /// Acceleration u (m/s²); null counts as invalid.
        accel: Option<f64>,
        /// A bot's latent state after choosing this input.
        #[serde(default)]
        truth: Option<TruthMsg>,
    },
    /// The page was hidden (another tab or window came in front of it) while it showed the
    /// road: the episode in progress is interrupted. Ignored at any other time.
    Hidden,
    /// The page's window lost the focus (another window was clicked or came in front of it;
    /// the keys held down were let go) while it showed the road: the episode in progress is
    /// interrupted. Ignored at any other time.
    Unfocused,
    /// The client saw the end of the episode.
    EpisodeDone {
        /// A bot's latent state at the end of the episode.
        #[serde(default)]
        truth: Option<TruthMsg>,
    },
    /// The answers after a condition (each an integer 1–7).
    Likert {
        /// Comfort.
        comfort: f64,
        /// Discomfort (raw; reverse-coded at export).
        discomfort: f64,
        /// Trust.
        trust: f64,
        /// Anticipation.
        anticipation: f64,
        /// Optional free comment.
        #[serde(default)]
        comment: Option<String>,
    },
}

/// The scene, for drawing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorldView {
    /// Lower road edge (m).
    pub road_y_min: f64,
    /// Upper road edge (m).
    pub road_y_max: f64,
    /// Lane width (m).
    pub lane_width: f64,
    /// Car length (m).
    pub car_length: f64,
    /// Car width (m).
    pub car_width: f64,
    /// Δt (s).
    pub dt: f64,
    /// Human steering bound (rad).
    pub steer_max: f64,
    /// Human acceleration bound (m/s²).
    pub accel_max: f64,
    /// Human speed bounds (m/s).
    pub v_min: f64,
    /// Human speed bounds (m/s).
    pub v_max: f64,
    /// Friction deceleration (m/s²).
    pub friction: f64,
}

/// One block of the participant's plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanEntry {
    /// Neutral label ("Practice", "Vehicle A", …).
    pub label: String,
    /// Episodes in it.
    pub episodes: usize,
}

/// What a bot is told beyond the page.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BotInfo {
    /// Controller of each block of the plan (practice first).
    pub controllers: Vec<String>,
    /// The server's configuration (TOML).
    pub config: String,
}

/// A message to the page or a bot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMsg {
    /// A new participant: ask for demographics.
    NeedDemographics,
    /// The participant's session is open.
    Welcome {
        /// Participant id.
        participant: String,
        /// Participant number (0-based order of registration; the trial of the records).
        number: usize,
        /// The participant had begun before; `block`/`episode` say where it goes on.
        resumed: bool,
        /// Block index to go on with (0 = practice).
        block: usize,
        /// Episode index within it.
        episode: usize,
        /// Wall-clock length of one Δt (ms).
        step_ms: u64,
        /// Steps per episode.
        steps: usize,
        /// The scene.
        world: WorldView,
        /// Practice, then the conditions in this participant's order.
        plan: Vec<PlanEntry>,
        /// For bots only.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        bot: Option<BotInfo>,
    },
    /// A block is about to begin: wait for `start`.
    Ready {
        /// Block index.
        block: usize,
        /// Its label.
        label: String,
    },
    /// An episode begins after a countdown.
    Episode {
        /// Block index.
        block: usize,
        /// Its label.
        label: String,
        /// Episode index within the block.
        episode: usize,
        /// Episodes in the block.
        episodes: usize,
        /// Countdown before the first step (ms).
        countdown_ms: u64,
        /// s^0.
        state: JointState,
    },
    /// Step t begins: the state s^t and the robot's control held for the step.
    Step {
        /// t.
        step: usize,
        /// s^t.
        state: JointState,
        /// a_R^t, held for the step.
        robot_control: Control,
        /// a_R^{t−1}, which the human sees when choosing a_H^t.
        robot_prev: Control,
        /// The human's control applied last step (its time mean).
        human_control: Control,
        /// Server time from the close of the last step to this message (ms).
        latency_ms: f64,
    },
    /// The episode in progress was interrupted and dropped: wait for `start`, then it is
    /// driven again from its start.
    Interrupted {
        /// Block index.
        block: usize,
        /// Its label.
        label: String,
        /// Episode index within the block.
        episode: usize,
        /// Why, for the participant.
        message: String,
    },
    /// The episode is over.
    EpisodeEnd {
        /// Episode index.
        episode: usize,
        /// The final state.
        state: JointState,
        /// Human lane progress.
        lane_progress: f64,
        /// The robot merged.
        merged: bool,
        /// A collision ended it.
        collision: bool,
    },
    /// Rate the vehicle just driven with.
    Likert {
        /// Block index.
        block: usize,
        /// Its label.
        label: String,
        /// (id, wording) of the items.
        items: Vec<(String, String)>,
    },
    /// A break before the next block.
    Break {
        /// The next block's label.
        next_label: String,
    },
    /// The study is complete.
    Done,
    /// The server already serves as many connections as `--max-connections` allows: nothing
    /// was opened, and the socket closes (a page or bot may try again later).
    Busy {
        /// Why, for the participant.
        message: String,
    },
    /// The session is refused (the socket closes).
    Refused {
        /// Why.
        message: String,
    },
    /// A message was not understood or not valid now (the session goes on).
    Error {
        /// What was wrong.
        message: String,
    },
}

impl ServerMsg {
    /// The JSON text of the message.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"type\":\"error\",\"message\":\"{e}\"}}"))
    }
}

/// Parses a client's text frame, refusing oversized ones before parsing.
pub fn parse_client(text: &str) -> Result<ClientMsg, String> {
    if text.len() > MAX_MESSAGE_BYTES {
        return Err(format!(
            "message of {} bytes refused (limit {MAX_MESSAGE_BYTES})",
            text.len()
        ));
    }
    serde_json::from_str(text).map_err(|e| format!("malformed message: {e}"))
}

/// One Likert answer, checked: an integer from 1 to 7.
pub fn likert_value(item: &str, value: f64) -> Result<u8, String> {
    if value.fract() == 0.0 && (1.0..=7.0).contains(&value) {
        Ok(value as u8)
    } else {
        Err(format!("`{item}` must be an integer from 1 to 7, got {value}"))
    }
}

/// A driver input clamped to the car's bounds: (control, the input was out of range or not
/// finite). A missing or non-finite component becomes 0 (no steering, no pedal).
pub fn clamp_input(
    steer: Option<f64>,
    accel: Option<f64>,
    steer_max: f64,
    accel_max: f64,
) -> (Control, bool) {
    let fix = |v: Option<f64>, max: f64| match v {
        Some(v) if v.is_finite() => (v.clamp(-max, max), v.abs() > max),
        _ => (0.0, true),
    };
    let (s, bad_s) = fix(steer, steer_max);
    let (a, bad_a) = fix(accel, accel_max);
    (Control::new(s, a), bad_s || bad_a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bot_truth_must_be_a_belief_with_bounded_weights() {
        let msg = |phi: f64, z: [f64; 2]| TruthMsg {
            phi,
            z,
            overlay: "spike".into(),
        };
        let t = msg(0.7, [0.4, -2.0]).to_truth().unwrap();
        assert_eq!((t.phi, t.z, t.overlay), (0.7, [0.4, -2.0], Overlay::Spike));
        assert!(msg(0.0, [MAX_TRUTH_Z, -MAX_TRUTH_Z]).to_truth().is_some());
        assert!(msg(1.0, [0.0; 2]).to_truth().is_some());
        // Once stored, and the analysis' φ BCE came out infinite.
        for phi in [1e308, -3.0, 1.5, f64::NAN, f64::INFINITY] {
            assert!(msg(phi, [0.5, 0.5]).to_truth().is_none(), "{phi}");
        }
        for z in [[1e308, 0.5], [0.5, f64::NAN], [0.5, -2e6]] {
            assert!(msg(0.5, z).to_truth().is_none(), "{z:?}");
        }
        assert!(TruthMsg {
            overlay: "other".into(),
            ..msg(0.5, [0.5; 2])
        }
        .to_truth()
        .is_none());
    }

    #[test]
    fn messages_parse_and_bad_ones_are_refused() {
        let m = parse_client(r#"{"type":"input","step":3,"t":12.5,"steer":0.1,"accel":-0.2}"#).unwrap();
        assert_eq!(
            m,
            ClientMsg::Input {
                step: 3,
                t: Some(12.5),
                steer: Some(0.1),
                accel: Some(-0.2),
                truth: None
            }
        );
        // JavaScript's JSON.stringify(NaN) is null: parsed, then counted invalid.
        let m = parse_client(r#"{"type":"input","step":0,"steer":null,"accel":1e300}"#).unwrap();
        let ClientMsg::Input { steer, accel, .. } = m else {
            panic!()
        };
        assert_eq!(
            clamp_input(steer, accel, 0.5, 0.5),
            (Control::new(0.0, 0.5), true)
        );
        assert_eq!(
            clamp_input(Some(0.1), Some(-0.5), 0.5, 0.5),
            (Control::new(0.1, -0.5), false)
        );
        for bad in [
            "",
            "{",
            "null",
            r#"{"type":"fly"}"#,
            r#"{"type":"input","step":-1}"#,
            "[1,2]",
        ] {
            assert!(parse_client(bad).is_err(), "{bad}");
        }
        let huge = format!(
            r#"{{"type":"hello","participant":"{}"}}"#,
            "x".repeat(MAX_MESSAGE_BYTES)
        );
        assert!(parse_client(&huge).unwrap_err().contains("refused"));
    }

    #[test]
    fn likert_values_are_integers_from_one_to_seven() {
        assert_eq!(likert_value("trust", 1.0), Ok(1));
        assert_eq!(likert_value("trust", 7.0), Ok(7));
        for bad in [0.0, 8.0, 3.5, f64::NAN, -1.0] {
            assert!(likert_value("trust", bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn server_messages_are_tagged_json() {
        let s = ServerMsg::Break {
            next_label: "Vehicle B".into(),
        }
        .to_json();
        assert_eq!(s, r#"{"type":"break","next_label":"Vehicle B"}"#);
        let back: ServerMsg = serde_json::from_str(&s).unwrap();
        assert_eq!(
            back,
            ServerMsg::Break {
                next_label: "Vehicle B".into()
            }
        );
    }
}
