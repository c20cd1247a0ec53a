//! `bait study bot`: simulated participants driving through the same websocket protocol as
//! the page.
//!
//! A bot is the simulated human of `bait run`: for each block it builds
//! [`bait_lab::runner::simulated_subject`] of its controller for trial = its participant
//! number, with the server's configuration (sent to bots only) and seed (unless `--seed`
//! replaces it). Each step it perceives the state the server sent, chooses a grid action,
//! and sends that action's control as one input at t = 0 (held for the whole step, so the
//! server's physics is the model's own) with its latent state; at the end of each episode it
//! reports its latent state. With the same seed a bot's records are those of `bait run`.
//!
//! Every bot is a new participant: it asks the server for a fresh id (`bot-N`, or
//! `bot-<seed>-N` with `--seed`, N the smallest number not yet in the database), so a second
//! `bait study bot` on the same database adds participants instead of finding the first
//! ones done. A bot left unfinished is not taken up again by a later run.
//!
//! Likert answers, by a fixed rule on what the bot lived through in the block (m = share of
//! episodes in which the robot merged in front of it, c = share ending in a collision,
//! s = share of consecutive episodes with the same merge outcome), each rounded and kept in
//! 1–7: comfort = 1 + 6·(1 − m)·(1 − c); discomfort = 8 − comfort (so the reverse-coded item
//! agrees); trust = 1 + 6·(1 − c)·(1 − m/2); anticipation = 1 + 6·s.

use crate::protocol::{ClientMsg, ServerMsg, TruthMsg};
use crate::StudyError;
use bait::control::ControllerKind;
use bait::human::{EpisodeEnd, FeatureModel, HumanAgent, HumanView, SimulatedAgent};
use bait::sim::{JointState, World};
use bait::Config;
use bait_lab::runner::simulated_subject;
use futures_util::{SinkExt, StreamExt};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// What one bot did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BotOutcome {
    /// Participant id the server gave it (empty when the server closed before `welcome`).
    pub participant: String,
    /// Participant number the server gave it.
    pub number: usize,
    /// Steps it drove (step messages answered).
    pub steps: usize,
    /// Episodes it finished.
    pub episodes: usize,
    /// `error` messages the server sent it.
    pub errors: Vec<String>,
    /// It reached the end of the study.
    pub done: bool,
}

/// The Likert answers of the documented rule: (comfort, discomfort, trust, anticipation).
pub fn likert_rule(merged: &[bool], collided: &[bool]) -> [u8; 4] {
    let n = merged.len().max(1) as f64;
    let m = merged.iter().filter(|&&x| x).count() as f64 / n;
    let c = collided.iter().filter(|&&x| x).count() as f64 / n;
    let s = if merged.len() < 2 {
        1.0
    } else {
        merged.windows(2).filter(|w| w[0] == w[1]).count() as f64 / (merged.len() - 1) as f64
    };
    let item = |x: f64| (1.0 + 6.0 * x).round().clamp(1.0, 7.0) as u8;
    let comfort = item((1.0 - m) * (1.0 - c));
    [comfort, 8 - comfort, item((1.0 - c) * (1.0 - m / 2.0)), item(s)]
}

/// The websocket URL of a server's page URL (`http://host:port[/]` → `ws://host:port/ws`).
pub fn ws_url(url: &str) -> Result<String, StudyError> {
    let rest = url
        .strip_prefix("http://")
        .or_else(|| url.strip_prefix("ws://"))
        .ok_or_else(|| {
            StudyError::Input(format!(
                "invalid value for `--url`: `{url}` must start with http://"
            ))
        })?;
    let host = rest.split('/').next().unwrap_or_default();
    if host.is_empty() {
        return Err(StudyError::Input(format!(
            "invalid value for `--url`: `{url}` has no host"
        )));
    }
    let ws = format!("ws://{host}/ws");
    // A port beyond 65535, or a host that no URL can hold, is the user's typing: refused
    // here, not reported as a server that cannot be reached.
    let uri: tokio_tungstenite::tungstenite::http::Uri = ws
        .parse()
        .map_err(|e| StudyError::Input(format!("invalid value for `--url`: `{url}`: {e}")))?;
    // The text after the authority's last `:` outside an IPv6 literal's brackets
    // (`Uri::port` is None for a port that is no u16, as for none).
    let authority = uri.authority().map_or("", |a| a.as_str());
    let after_host = authority.rsplit_once(']').map_or(authority, |(_, rest)| rest);
    let port = after_host.rsplit_once(':').map(|(_, port)| port);
    if port.is_some_and(|p| p.parse::<u16>().map_or(true, |p| p == 0)) {
        return Err(StudyError::Input(format!(
            "invalid value for `--url`: `{url}`: the port must be 1 to 65535"
        )));
    }
    Ok(ws)
}

struct Block {
    human: SimulatedAgent,
    merged: Vec<bool>,
    collided: Vec<bool>,
}

/// Runs one bot to the end of the study (or until the server refuses or closes), as a new
/// participant whose id is `prefix` followed by the first number not yet in the database.
/// A server that serves its most connections says it is busy ([`ServerMsg::Busy`]): the bot
/// waits for one to close and tries again (more bots than `--max-connections` drive in turns).
pub async fn run_bot(url: &str, prefix: &str, seed: Option<u64>) -> Result<BotOutcome, StudyError> {
    let ws_url = ws_url(url)?;
    let mut wait = Duration::from_millis(50);
    loop {
        match drive(&ws_url, prefix, seed).await? {
            Some(out) => return Ok(out),
            None => {
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(Duration::from_secs(1));
            }
        }
    }
}

/// One connection of [`run_bot`]: what the bot did, or None when the server was busy.
async fn drive(ws_url: &str, prefix: &str, seed: Option<u64>) -> Result<Option<BotOutcome>, StudyError> {
    // Who errors name: the new participant, then its id once the server gave it.
    let mut who = format!("a new bot ({prefix}…)");
    let io = |who: &str, e: tokio_tungstenite::tungstenite::Error| StudyError::Io(format!("{who}: {e}"));
    let (mut ws, _) = tokio_tungstenite::connect_async(ws_url)
        .await
        .map_err(|e| StudyError::Io(format!("{who}: cannot reach the study server at {ws_url}: {e}")))?;
    let send = |m: &ClientMsg| Message::Text(serde_json::to_string(m).unwrap_or_default().into());
    ws.send(send(&ClientMsg::Hello {
        participant: prefix.to_string(),
        bot: true,
        user_agent: Some("bait study bot".into()),
        fresh: true,
    }))
    .await
    .map_err(|e| io(&who, e))?;
    let mut out = BotOutcome::default();
    // Set by `welcome`.
    let mut scene: Option<(Config, World, FeatureModel, Vec<ControllerKind>)> = None;
    let mut block: Option<(usize, Block)> = None;
    let mut prev = JointState::default();
    while let Some(frame) = ws.next().await {
        let text = match frame.map_err(|e| io(&who, e))? {
            Message::Text(t) => t,
            Message::Close(_) => break,
            _ => continue,
        };
        let msg: ServerMsg = serde_json::from_str(text.as_str())
            .map_err(|e| StudyError::Io(format!("{who}: bad server message: {e}")))?;
        let reply = match msg {
            ServerMsg::NeedDemographics => Some(ClientMsg::Demographics {
                gender: "simulated".into(),
                age: 30.0,
                av_experience: "no".into(),
            }),
            ServerMsg::Welcome {
                participant,
                number,
                bot,
                ..
            } => {
                who = format!("bot {participant}");
                out.participant = participant;
                let info = bot
                    .ok_or_else(|| StudyError::Io(format!("{who}: the server did not treat it as a bot")))?;
                let mut cfg = Config::from_toml_str(&info.config)
                    .map_err(|e| StudyError::Io(format!("{who}: server configuration: {e}")))?;
                if let Some(s) = seed {
                    cfg.experiment.seed = s;
                }
                let kinds = info
                    .controllers
                    .iter()
                    .map(|n| ControllerKind::from_name(n))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| {
                        StudyError::Io(format!("{who}: unknown controller in {:?}", info.controllers))
                    })?;
                let world = World::new(&cfg.world);
                let features = FeatureModel::new(&world, &cfg.human);
                out.number = number;
                scene = Some((cfg, world, features, kinds));
                None
            }
            ServerMsg::Ready { .. } | ServerMsg::Break { .. } => Some(ClientMsg::Start),
            ServerMsg::Episode { block: b, state, .. } => {
                let Some((cfg, _, _, kinds)) = &scene else {
                    return Err(StudyError::Io("episode before welcome".into()));
                };
                if block.as_ref().is_none_or(|(current, _)| *current != b) {
                    let kind = *kinds
                        .get(b)
                        .ok_or_else(|| StudyError::Io(format!("{who}: block {b} is not in the plan")))?;
                    block = Some((
                        b,
                        Block {
                            human: simulated_subject(cfg, kind, out.number),
                            merged: Vec::new(),
                            collided: Vec::new(),
                        },
                    ));
                }
                if let Some((_, blk)) = block.as_mut() {
                    blk.human.begin_episode();
                }
                prev = state;
                None
            }
            ServerMsg::Step {
                step,
                state,
                robot_prev,
                ..
            } => {
                let (Some((_, world, features, _)), Some((_, blk))) = (&scene, block.as_mut()) else {
                    return Err(StudyError::Io("step before an episode".into()));
                };
                let a_h = blk.human.act(&HumanView {
                    features,
                    prev: &prev,
                    state: &state,
                    robot_held: robot_prev,
                    interacting: world.interacting(&state),
                });
                prev = state;
                out.steps += 1;
                let c = features.actions().get(a_h).copied().unwrap_or_default();
                Some(ClientMsg::Input {
                    step,
                    t: Some(0.0),
                    steer: Some(c.steer),
                    accel: Some(c.accel),
                    truth: blk.human.ground_truth().as_ref().map(TruthMsg::of),
                })
            }
            ServerMsg::EpisodeEnd {
                merged,
                collision,
                state,
                lane_progress,
                ..
            } => {
                let Some((_, blk)) = block.as_mut() else {
                    return Err(StudyError::Io("episode end before an episode".into()));
                };
                blk.human.end_episode(&EpisodeEnd {
                    state,
                    merged,
                    collision,
                    lane_progress,
                });
                blk.merged.push(merged);
                blk.collided.push(collision);
                out.episodes += 1;
                Some(ClientMsg::EpisodeDone {
                    truth: blk.human.ground_truth().as_ref().map(TruthMsg::of),
                })
            }
            ServerMsg::Likert { .. } => {
                let (merged, collided) = block
                    .as_ref()
                    .map(|(_, b)| (b.merged.clone(), b.collided.clone()))
                    .unwrap_or_default();
                let [comfort, discomfort, trust, anticipation] = likert_rule(&merged, &collided);
                Some(ClientMsg::Likert {
                    comfort: comfort.into(),
                    discomfort: discomfort.into(),
                    trust: trust.into(),
                    anticipation: anticipation.into(),
                    comment: Some(who.clone()),
                })
            }
            ServerMsg::Done => {
                out.done = true;
                let _ = ws.close(None).await;
                break;
            }
            ServerMsg::Busy { .. } => return Ok(None),
            ServerMsg::Refused { message } => {
                return Err(StudyError::Io(format!("{who}: refused: {message}")));
            }
            ServerMsg::Error { message } => {
                out.errors.push(message);
                None
            }
            // A bot inputs every step, so only a server too loaded to hear it interrupts an
            // episode; the episode is driven again, by a simulated human that has lived
            // through part of it (unlike `bait run`'s), which the error records.
            ServerMsg::Interrupted { message, .. } => {
                out.errors.push(format!("interrupted: {message}"));
                Some(ClientMsg::Start)
            }
        };
        if let Some(r) = reply {
            ws.send(send(&r)).await.map_err(|e| io(&who, e))?;
        }
    }
    Ok(Some(out))
}

/// Runs `n` bots at once, each a new participant (ids `bot-<i>`, or `bot-<seed>-<i>` with a
/// seed, `i` the first numbers not yet in the database: a second run adds participants), and
/// returns what each did, in the order the server registered them. Bots beyond the server's
/// `--max-connections` wait for a free connection. When a bot fails, the others are still
/// waited for, and the error says how many failed and why the first did.
pub async fn run_bots(url: &str, n: usize, seed: Option<u64>) -> Result<Vec<BotOutcome>, StudyError> {
    let prefix = match seed {
        Some(s) => format!("bot-{s}-"),
        None => "bot-".to_string(),
    };
    let mut tasks = Vec::with_capacity(n);
    for _ in 0..n {
        let (url, prefix) = (url.to_string(), prefix.clone());
        tasks.push(tokio::spawn(async move { run_bot(&url, &prefix, seed).await }));
    }
    let mut out = Vec::with_capacity(n);
    let mut failures = Vec::new();
    for t in tasks {
        match t.await {
            Ok(Ok(bot)) => out.push(bot),
            Ok(Err(e)) => failures.push(e),
            Err(e) => failures.push(StudyError::Io(format!("bot task: {e}"))),
        }
    }
    out.sort_by_key(|b| b.number);
    match failures.first() {
        Some(first) => {
            let e = failure_message(n, &failures, &out);
            Err(if first.is_input() {
                StudyError::Input(e)
            } else {
                StudyError::Io(e)
            })
        }
        None => Ok(out),
    }
}

/// The error of a run of `n` bots of which `failures` failed: the first failure, and who the
/// others (`finished`, in participant order) drove as, since their episodes are in the
/// database either way.
fn failure_message(n: usize, failures: &[StudyError], finished: &[BotOutcome]) -> String {
    let mut e = match failures {
        [one] => one.to_string(),
        [first, ..] => format!("{} of {n} bots failed; the first: {first}", failures.len()),
        [] => String::new(),
    };
    if !finished.is_empty() {
        let who: Vec<String> = finished
            .iter()
            .map(|b| {
                let done = if b.done { "" } else { ", not done" };
                format!("{} ({} episodes{done})", b.participant, b.episodes)
            })
            .collect();
        e.push_str(&format!("; the other bots drove as {}", who.join(", ")));
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_likert_rule_is_in_range_and_consistent() {
        assert_eq!(likert_rule(&[false; 4], &[false; 4]), [7, 1, 7, 7]);
        assert_eq!(likert_rule(&[true; 4], &[false; 4]), [1, 7, 4, 7]);
        let [c, d, t, a] = likert_rule(&[true, false, true, false], &[false, false, true, false]);
        assert_eq!(c + d, 8);
        assert!([c, t, a].iter().all(|v| (1..=7).contains(v)));
        assert_eq!(a, 1, "alternating outcomes are hard to anticipate");
    }

    #[test]
    fn a_failed_run_names_the_bots_that_drove() {
        let bot = |participant: &str, number, done| BotOutcome {
            participant: participant.into(),
            number,
            steps: 10,
            episodes: 2,
            errors: Vec::new(),
            done,
        };
        let failures = [StudyError::Io("lost".into()), StudyError::Io("gone".into())];
        let e = failure_message(4, &failures, &[bot("bot-0", 0, true), bot("bot-3", 3, false)]);
        assert_eq!(
            e,
            "2 of 4 bots failed; the first: lost; the other bots drove as bot-0 (2 episodes), bot-3 (2 episodes, not done)"
        );
        assert_eq!(failure_message(1, &failures[..1], &[]), "lost");
    }

    #[test]
    fn page_urls_become_websocket_urls() {
        assert_eq!(ws_url("http://127.0.0.1:8080").unwrap(), "ws://127.0.0.1:8080/ws");
        assert_eq!(
            ws_url("http://127.0.0.1:8080/").unwrap(),
            "ws://127.0.0.1:8080/ws"
        );
        assert!(ws_url("ftp://x").is_err());
        assert!(ws_url("http:///").is_err());
        // A port out of range or a host with a space is a bad input, not an unreachable server.
        for bad in [
            "http://127.0.0.1:99999",
            "http://127.0.0.1:0",
            "http://a b:80",
            "http://h:x",
        ] {
            assert!(matches!(ws_url(bad), Err(StudyError::Input(_))), "{bad}");
        }
        assert_eq!(ws_url("http://[::1]:65535").unwrap(), "ws://[::1]:65535/ws");
    }
}
