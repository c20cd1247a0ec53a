//! One participant's session on the server: the study protocol (demographics, practice,
//! the conditions in counterbalanced order, Likert items, breaks), the live physics and the
//! closed loop, which is [`bait::session::Session`] and nothing else.
//!
//! A driver runs on its own thread, fed the client's messages by the websocket task. Each
//! Δt it opens a window of `step_ms`, collects the driver's inputs, integrates them
//! ([`crate::physics`]), hands the observed state and the time-mean control to
//! [`Session::step`], sends the robot's next control, and commits the step. On resume it
//! rebuilds the block's session with the same random streams as the batch runner
//! (`bait_lab::runner::build_controller`, the filter's stream of
//! `bait_lab::runner::run_trial_observed`, trial = participant number) and replays the
//! block's finished episodes from the log through it, which restores the filter and the
//! controller exactly; an episode the client left unfinished is played again from its start.
//!
//! When the server cannot go on (its database or the loop fails), the page is told to call
//! the experimenter, and the reason goes to the server's log (and to the session's row, once
//! there is one), never to the page: it names the database file, and the page of a server
//! listening on every interface is anyone's.

use crate::db::{DbError, Participant, Response, StepExtras, StudyDb};
use crate::physics::{advance, overall_mean, part_means, Sample};
use crate::protocol::{
    clamp_input, likert_value, BotInfo, ClientMsg, PlanEntry, ServerMsg, WorldView, LIKERT_ITEMS,
    MAX_COMMENT_CHARS,
};
use crate::Study;
use bait::control::ControllerKind;
use bait::rng::{stream, Purpose};
use bait::session::{HumanInput, Session};
use bait::sim::{Control, World};
use bait_lab::records::{EpisodeRecord, StepRecord};
use bait_lab::runner::{build_controller, EpisodeContext, PredictionObserver, StepContext, TrialObserver};
use std::cell::Cell;
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::mpsc::error::TrySendError;

/// What the websocket task hands a driver.
#[derive(Debug)]
pub enum Inbound {
    /// A parsed message and when it arrived.
    Msg(Instant, ClientMsg),
    /// A frame that could not be used (why).
    Bad(String),
}

/// What a driver hands the websocket task.
#[derive(Debug)]
pub enum Outbound {
    /// A text frame.
    Text(String),
    /// Close the socket.
    Close,
}

/// Everything the drivers share.
pub struct Shared {
    /// The study.
    pub study: Study,
    /// The database.
    pub db: Mutex<StudyDb>,
    /// Participants with a live session, each with the flag a newer connection under the
    /// same id raises to take the session over.
    pub active: Mutex<HashMap<String, Arc<AtomicBool>>>,
    /// The server is stopping.
    pub stopping: AtomicBool,
    /// Websocket connections open (at most [`Study::max_connections`]); an `Arc` of its own,
    /// since a connection's task may outlive the server's stop, and must not hold the
    /// database open.
    pub connections: Arc<AtomicUsize>,
    /// Websocket handshakes refused because every connection was taken.
    pub refused_connections: AtomicUsize,
}

impl Shared {
    /// What the drivers of `study` on `db` share: no one connected yet.
    pub fn new(study: Study, db: StudyDb) -> Self {
        Self {
            study,
            db: Mutex::new(db),
            active: Mutex::new(HashMap::new()),
            stopping: AtomicBool::new(false),
            connections: Arc::new(AtomicUsize::new(0)),
            refused_connections: AtomicUsize::new(0),
        }
    }

    fn db(&self) -> MutexGuard<'_, StudyDb> {
        self.db.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Why a driver stopped before the end.
#[derive(Debug)]
enum Stop {
    /// The client went away.
    Gone,
    /// The server is stopping.
    Stopping,
    /// A newer connection under the same participant id takes the session over.
    Replaced,
    /// The database failed.
    Db(DbError),
    /// The loop refused an observation (a bug or a bad configuration).
    Session(String),
    /// The episode in progress was not driven: it is dropped and driven again.
    Interrupted {
        /// Why, for the participant.
        why: String,
        /// The session had begun the episode (its countdown was over), so it must be rebuilt.
        begun: bool,
    },
}

impl From<DbError> for Stop {
    fn from(e: DbError) -> Self {
        Stop::Db(e)
    }
}

/// Removes the participant from the live set when the driver ends.
struct ActiveGuard<'a> {
    shared: &'a Shared,
    id: String,
}

impl Drop for ActiveGuard<'_> {
    fn drop(&mut self) {
        self.shared
            .active
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .remove(&self.id);
    }
}

/// How long a connection waits for the session it takes over to let the participant go (a
/// driver notices within 100 ms unless it is rebuilding a session, which takes a second or
/// two for a participant far into a block).
const TAKEOVER_WAIT: Duration = Duration::from_secs(10);

/// A block of the plan: the practice (block 0) or a condition.
#[derive(Debug, Clone)]
struct Block {
    kind: ControllerKind,
    label: String,
    episodes: usize,
}

struct Driver<'a> {
    shared: &'a Shared,
    /// Who the log lines name: the participant once known.
    who: String,
    inbox: Receiver<Inbound>,
    out: tokio::sync::mpsc::Sender<Outbound>,
    /// A message could not be queued: the client does not read (its queue is full).
    unread: Cell<bool>,
    /// Raised by a newer connection under this driver's participant id ([`Driver::claim`]).
    replaced: Arc<AtomicBool>,
    bad_messages: usize,
    invalid_inputs: usize,
}

/// The messages to a client that may wait for it to read them; a client that leaves more
/// unread is dropped (a client that sends bad frames and never reads their errors once grew
/// the server's memory without bound).
pub const OUTBOUND_CAPACITY: usize = 4096;

/// Runs one client's session to its end; never panics on client input.
pub fn run(shared: Arc<Shared>, inbox: Receiver<Inbound>, out: tokio::sync::mpsc::Sender<Outbound>) {
    let mut d = Driver::new(&shared, inbox, out);
    d.session();
    d.send_close();
}

/// The refused client messages of one connection that the log shows (the rest are counted).
const LOGGED_REFUSALS: usize = 10;

/// The most characters of a client's text that a log line or an error quotes.
const MAX_QUOTED_CHARS: usize = 200;

/// The interruption of an episode whose page stopped being driven (the client said
/// `hidden` or `unfocused`), in its countdown or (`begun`) after; None for any other message.
fn left_page(m: &ClientMsg, begun: bool) -> Option<Stop> {
    let why = match m {
        ClientMsg::Hidden => "the page was hidden (another tab or window came in front of it)",
        ClientMsg::Unfocused => {
            "the window lost the focus (another window was clicked or came in front of it)"
        }
        _ => return None,
    };
    Some(Stop::Interrupted {
        why: why.into(),
        begun,
    })
}

/// The most characters of a client's user agent that are stored (a browser's is a few hundred;
/// what a client sends beyond this is cut, so a scripted client cannot grow the database by a
/// message's worth with every session).
pub const MAX_USER_AGENT_CHARS: usize = 512;

/// The most characters of a participant's gender that are stored.
const MAX_GENDER_CHARS: usize = 64;

/// A control character, or a bidirectional or zero-width format character: what changes how
/// the text around it reads without showing itself.
fn is_hidden_char(c: char) -> bool {
    c.is_control()
        || matches!(
            c,
            '\u{061c}'
                | '\u{180e}'
                | '\u{200b}'..='\u{200f}'
                | '\u{202a}'..='\u{202e}'
                | '\u{2060}'..='\u{2064}'
                | '\u{2066}'..='\u{2069}'
                | '\u{feff}'
        )
}

/// `text` with every control character and every bidirectional or zero-width format
/// character escaped (`\n`, `\u{1b}`, `\u{202e}`, …) and cut after `max` characters (marked
/// `…`): what a log line may quote of a client's text.
fn quoted_cut(text: &str, max: usize) -> String {
    let mut out = String::new();
    for c in text.chars().take(max) {
        if is_hidden_char(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    if text.chars().nth(max).is_some() {
        out.push('…');
    }
    out
}

fn label_of(position: usize) -> String {
    let letter = (b'A' + (position % 26) as u8) as char;
    if position < 26 {
        format!("Vehicle {letter}")
    } else {
        format!("Vehicle {letter}{}", position / 26)
    }
}

/// What a participant id must be ([`valid_id`]), as the page is told.
const ID_RULE: &str =
    "the participant id must be 1-64 letters, digits, '-', '_' or '.', beginning with a letter or a digit";

fn valid_id(id: &str) -> bool {
    id.len() <= 64 && valid_id_chars(id)
}

/// An id of the rule before ids had to begin with a letter or a digit (1–64 letters, digits,
/// `-`, `_` or `.`): a participant registered under one may still come back
/// ([`Driver::returning_under_old_id`]); the export writes it as text ([`crate::export`]).
fn old_rule_id(id: &str) -> bool {
    !id.is_empty() && id.len() <= 64 && id_chars(id)
}

/// Letters, digits, `-`, `_` and `.` only.
fn id_chars(id: &str) -> bool {
    id.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
}

/// Letters, digits, `-`, `_` and `.`, beginning with a letter or a digit: an id is written
/// into the export's cells as it is, and a cell that begins with `-` (`-A1`) is one a
/// spreadsheet runs as a formula.
fn valid_id_chars(id: &str) -> bool {
    id.chars().next().is_some_and(|c| c.is_ascii_alphanumeric()) && id_chars(id)
}

/// The longest prefix of a fresh bot's id: with the 20 digits of the largest number, the id
/// is a valid one of at most 64 characters.
const MAX_PREFIX_CHARS: usize = 44;

/// A fresh bot's prefix: plain, short enough, and ending in a character that is no digit, so
/// that its ids (the prefix and a number) are never bare numbers, which a person may type,
/// and never run into the prefix's own digits.
fn valid_prefix(prefix: &str) -> bool {
    prefix.len() <= MAX_PREFIX_CHARS
        && valid_id_chars(prefix)
        && prefix.chars().last().is_some_and(|c| !c.is_ascii_digit())
}

impl<'a> Driver<'a> {
    /// The driver of a connection that has not said `hello` yet.
    fn new(shared: &'a Shared, inbox: Receiver<Inbound>, out: tokio::sync::mpsc::Sender<Outbound>) -> Self {
        Self {
            shared,
            who: "a client (before hello)".into(),
            inbox,
            out,
            unread: Cell::new(false),
            replaced: Arc::new(AtomicBool::new(false)),
            bad_messages: 0,
            invalid_inputs: 0,
        }
    }

    /// Queues a message; when the client's queue is full, the session ends at the next read
    /// ([`Driver::next`]) as if the client had left (a client that is gone is heard there
    /// too, as its inbox closes).
    fn send(&self, msg: &ServerMsg) {
        if let Err(TrySendError::Full(_)) = self.out.try_send(Outbound::Text(msg.to_json())) {
            self.unread.set(true);
        }
    }

    fn send_close(&self) {
        let _ = self.out.try_send(Outbound::Close);
    }

    /// Tells the page that the session ends: `what` went wrong, and the experimenter is to be
    /// called. The reason is for the server's log (the caller's), not for the page: it names
    /// the database file (every [`DbError`] does), which a client of a server listening on
    /// every interface must not learn; `what` is a fixed phrase, so nothing read at run time
    /// can get into the message.
    fn refuse(&self, what: &'static str) {
        self.send(&ServerMsg::Refused {
            message: format!("{what}; please call the experimenter (the server's log has the reason)"),
        });
    }

    fn error(&self, message: impl Into<String>) {
        self.send(&ServerMsg::Error {
            message: message.into(),
        });
    }

    /// The next usable message before `deadline` (None when it passes). Bad frames are
    /// answered with an error and counted.
    fn next(&mut self, deadline: Option<Instant>) -> Result<Option<(Instant, ClientMsg)>, Stop> {
        loop {
            if self.shared.stopping.load(Ordering::Relaxed) {
                return Err(Stop::Stopping);
            }
            if self.replaced.load(Ordering::Relaxed) {
                return Err(Stop::Replaced);
            }
            if self.unread.get() {
                crate::log_line!(
                    "study: {}: {OUTBOUND_CAPACITY} messages to the client are unread: its connection is dropped",
                    self.who
                );
                return Err(Stop::Gone);
            }
            // Wake up at least every 100 ms to notice a stopping server.
            let slice = Duration::from_millis(100);
            let wait = match deadline {
                Some(d) => {
                    let now = Instant::now();
                    if now >= d {
                        return Ok(None);
                    }
                    (d - now).min(slice)
                }
                None => slice,
            };
            match self.inbox.recv_timeout(wait) {
                Ok(Inbound::Msg(at, m)) => return Ok(Some((at, m))),
                Ok(Inbound::Bad(why)) => {
                    self.bad_messages += 1;
                    // The reason quotes the client's text: escaped and cut, so that it cannot
                    // forge log lines or reach the terminal; and logged for the first few
                    // refusals of a connection only, so that a flood cannot fill the log.
                    let why = quoted_cut(&why, MAX_QUOTED_CHARS);
                    if self.bad_messages <= LOGGED_REFUSALS {
                        crate::log_line!("study: {}: refused a client message: {why}", self.who);
                    }
                    if self.bad_messages == LOGGED_REFUSALS {
                        crate::log_line!(
                            "study: {}: {LOGGED_REFUSALS} messages refused on this connection; its further refusals are \
                             counted in its session row, not logged",
                            self.who
                        );
                    }
                    self.error(why);
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Err(Stop::Gone),
            }
        }
    }

    /// Waits for a message `want` accepts, answering others with an error (inputs, and a
    /// page hidden or unfocused between episodes, are dropped silently: a page sends them whenever it
    /// can).
    fn expect<T>(&mut self, mut want: impl FnMut(&mut Self, ClientMsg) -> Option<T>) -> Result<T, Stop> {
        loop {
            let Some((_, m)) = self.next(None)? else { continue };
            if matches!(
                m,
                ClientMsg::Input { .. }
                    | ClientMsg::EpisodeDone { .. }
                    | ClientMsg::Hidden
                    | ClientMsg::Unfocused
            ) {
                continue;
            }
            if let Some(t) = want(self, m) {
                return Ok(t);
            }
        }
    }

    fn session(&mut self) {
        let (id, bot, user_agent, fresh) = match self.expect(|d, m| match m {
            ClientMsg::Hello {
                participant,
                bot: true,
                user_agent,
                fresh: true,
            } if valid_prefix(&participant) => {
                Some((participant, true, user_agent.unwrap_or_default(), true))
            }
            ClientMsg::Hello {
                fresh: true,
                bot: true,
                ..
            } => {
                d.error(format!(
                    "a fresh bot's id prefix must be 1-{MAX_PREFIX_CHARS} letters, digits, '-', '_' or '.', \
                     beginning with a letter or a digit and ending in no digit"
                ));
                None
            }
            ClientMsg::Hello { fresh: true, .. } => {
                d.error("only a bot (`bot: true`) may ask for a fresh participant id");
                None
            }
            ClientMsg::Hello {
                participant,
                bot,
                user_agent,
                fresh: false,
            } if valid_id(&participant) || d.returning_under_old_id(&participant) => {
                Some((participant, bot, user_agent.unwrap_or_default(), false))
            }
            ClientMsg::Hello { .. } => {
                d.error(ID_RULE);
                None
            }
            _ => {
                d.error("expected `hello` first");
                None
            }
        }) {
            Ok(x) => x,
            Err(_) => return,
        };
        let id = if fresh {
            match self.fresh_id(&id) {
                Ok(id) => id,
                Err(e) => {
                    crate::log_line!("study: a fresh bot ({id}…): {e}");
                    self.refuse("the server cannot read the study data");
                    return;
                }
            }
        } else {
            match self.claim(&id) {
                Ok(true) => id,
                Ok(false) => {
                    self.send(&ServerMsg::Refused {
                        message: format!(
                            "participant {id} is still connected in another tab or window, which does not let go: \
                             close it, then reload this page"
                        ),
                    });
                    return;
                }
                Err(_) => return,
            }
        };
        let _guard = ActiveGuard {
            shared: self.shared,
            id: id.clone(),
        };
        self.who = format!("participant {id}");
        let mut session_id = None;
        let user_agent: String = user_agent.chars().take(MAX_USER_AGENT_CHARS).collect();
        let result = self.participant(&id, bot, &user_agent, &mut session_id);
        let reason = match &result {
            Ok(()) => "done".to_string(),
            Err(Stop::Gone) => "client vanished".into(),
            Err(Stop::Replaced) => {
                self.send(&ServerMsg::Refused {
                    message: "this session goes on in another tab or window, opened later with the same participant \
                              id; this one is closed"
                        .into(),
                });
                "replaced by a newer connection".into()
            }
            Err(Stop::Stopping) => {
                self.send(&ServerMsg::Refused {
                    message: "the study server was stopped; when it runs again, reload this page and enter \
                              the same participant id to go on where you left"
                        .into(),
                });
                "server stopped".into()
            }
            Err(Stop::Db(e)) => {
                crate::log_line!("study: participant {id}: {e}");
                self.refuse("the server cannot use the study data");
                format!("database error: {e}")
            }
            // An interrupted episode is driven again within `block`; none gets this far.
            Err(Stop::Interrupted { why, .. }) => format!("interrupted: {why}"),
            Err(Stop::Session(e)) => {
                // A logged step the loop cannot replay names the database file too.
                crate::log_line!("study: participant {id}: {e}");
                self.refuse("the server stopped this session");
                format!("loop error: {e}")
            }
        };
        if let Some(sid) = session_id {
            if let Err(e) = self
                .shared
                .db()
                .end_session(sid, &reason, self.invalid_inputs, self.bad_messages)
            {
                crate::log_line!("study: participant {id}: closing the session row: {e}");
            }
        }
    }

    /// Whether `id`, which today's rule refuses ([`valid_id`]), is one of the rule before
    /// ([`old_rule_id`]) under which a participant is registered: such a participant may
    /// resume; no new participant is registered under it. A database that cannot be read
    /// refuses the id.
    fn returning_under_old_id(&self, id: &str) -> bool {
        old_rule_id(id) && matches!(self.shared.db().participant(id), Ok(Some(_)))
    }

    /// The id of a new participant: `prefix` and the smallest number that gives an id
    /// neither registered nor connected, which it reserves (marks connected).
    fn fresh_id(&self, prefix: &str) -> Result<String, DbError> {
        let mut active = self
            .shared
            .active
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let mut taken: HashSet<String> = self
            .shared
            .db()
            .participants_with_prefix(prefix)?
            .into_iter()
            .collect();
        taken.extend(active.keys().filter(|id| id.starts_with(prefix)).cloned());
        let free = |n: &u64| !taken.contains(&format!("{prefix}{n}"));
        // When each of 0..k is taken, the k ids taken are those, and k is free.
        let k = taken.len() as u64;
        let id = format!("{prefix}{}", (0..k).find(free).unwrap_or(k));
        active.insert(id.clone(), Arc::clone(&self.replaced));
        Ok(id)
    }

    /// Marks participant `id` connected to this driver. A session already live under the id
    /// (a tab the participant left open, or a connection that dropped without closing, which
    /// the server would otherwise hear of only when its pings go unanswered) is told to stop,
    /// and this connection takes over once it has let go: Ok(false) when it has not within
    /// [`TAKEOVER_WAIT`].
    fn claim(&mut self, id: &str) -> Result<bool, Stop> {
        let until = Instant::now() + TAKEOVER_WAIT;
        loop {
            {
                let mut active = self
                    .shared
                    .active
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                match active.get(id) {
                    None => {
                        active.insert(id.to_string(), Arc::clone(&self.replaced));
                        return Ok(true);
                    }
                    Some(live) => live.store(true, Ordering::Relaxed),
                }
            }
            if Instant::now() >= until {
                return Ok(false);
            }
            if self.shared.stopping.load(Ordering::Relaxed) {
                return Err(Stop::Stopping);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn register(&mut self, id: &str, bot: bool) -> Result<Participant, Stop> {
        self.send(&ServerMsg::NeedDemographics);
        let (gender, age, av) = self.expect(|d, m| match m {
            ClientMsg::Demographics {
                gender,
                age,
                av_experience,
            } => {
                let gender = gender.trim().to_string();
                let av = av_experience.trim().to_ascii_lowercase();
                if gender.is_empty() || gender.chars().count() > MAX_GENDER_CHARS {
                    d.error(format!("gender: 1-{MAX_GENDER_CHARS} characters"));
                    None
                } else if gender.chars().any(is_hidden_char) {
                    d.error("gender: no control, bidirectional or zero-width characters");
                    None
                } else if !(age.fract() == 0.0 && (0.0..=120.0).contains(&age)) {
                    d.error(format!(
                        "age must be a whole number of years from 0 to 120, got {age}"
                    ));
                    None
                } else if av != "yes" && av != "no" {
                    d.error("av_experience must be `yes` or `no`");
                    None
                } else {
                    Some((gender, age as u32, av))
                }
            }
            _ => {
                d.error("expected `demographics`");
                None
            }
        })?;
        let study = &self.shared.study;
        let participant = self.shared.db().register(id, &gender, age, &av, bot, |number| {
            study
                .counterbalance
                .order(number)
                .iter()
                .map(|&i| study.conditions[i].name().to_string())
                .collect()
        })?;
        Ok(participant)
    }

    fn participant(
        &mut self,
        id: &str,
        bot: bool,
        user_agent: &str,
        session_id: &mut Option<i64>,
    ) -> Result<(), Stop> {
        let existing = self.shared.db().participant(id)?;
        let resumed = existing.is_some();
        let p = match existing {
            Some(p) => p,
            None if valid_id(id) => self.register(id, bot)?,
            // An id of the old rule let in as a participant's ([`Driver::returning_under_old_id`])
            // whose row has gone since (deleted by hand while the claim waited): no new
            // participant is registered under it.
            None => {
                crate::log_line!(
                    "study: participant {id}: the row of this id of the old rule has gone; refused"
                );
                self.send(&ServerMsg::Refused {
                    message: ID_RULE.into(),
                });
                return Ok(());
            }
        };
        let study = &self.shared.study;
        let mut blocks = vec![Block {
            kind: ControllerKind::KeepLane,
            label: "Practice".into(),
            episodes: 1,
        }];
        blocks.extend(p.conditions.iter().enumerate().map(|(i, &kind)| Block {
            kind,
            label: label_of(i),
            episodes: study.episodes,
        }));
        // Where to go on: the first block with an unfinished episode or a missing response.
        let mut at = (blocks.len(), 0);
        for (b, block) in blocks.iter().enumerate() {
            let done = self.shared.db().finished_episodes(&p.participant, b)?.len();
            let answered = b == 0 || self.shared.db().has_response(&p.participant, b)?;
            if done < block.episodes || !answered {
                at = (b, done.min(block.episodes));
                break;
            }
        }
        *session_id = Some(
            self.shared
                .db()
                .begin_session(&p.participant, user_agent, at.0, at.1)?,
        );
        let cfg = &study.cfg;
        let world = World::new(&cfg.world);
        self.send(&ServerMsg::Welcome {
            participant: p.participant.clone(),
            number: p.number,
            resumed,
            block: at.0,
            episode: at.1,
            step_ms: study.step_ms,
            steps: cfg.experiment.steps,
            world: WorldView {
                road_y_min: cfg.world.road_y_min,
                road_y_max: cfg.world.road_y_max,
                lane_width: cfg.world.lane_width,
                car_length: cfg.world.car_length,
                car_width: cfg.world.car_width,
                dt: cfg.world.dt,
                steer_max: world.human.steer_max,
                accel_max: world.human.accel_max,
                v_min: world.human.v_min,
                v_max: world.human.v_max,
                friction: world.human.friction,
            },
            plan: blocks
                .iter()
                .map(|b| PlanEntry {
                    label: b.label.clone(),
                    episodes: b.episodes,
                })
                .collect(),
            bot: p.bot.then(|| BotInfo {
                controllers: blocks.iter().map(|b| b.kind.name().to_string()).collect(),
                config: cfg.to_toml_string(),
            }),
        });
        let sid = session_id.unwrap_or_default();
        for b in at.0..blocks.len() {
            let first_episode = if b == at.0 { at.1 } else { 0 };
            // A block whose every episode is driven (the participant left at its questions)
            // goes on at its questions: no Start screen for nothing to drive, and no replay.
            let to_drive = first_episode < blocks[b].episodes;
            if b == at.0 && to_drive {
                self.send(&ServerMsg::Ready {
                    block: b,
                    label: blocks[b].label.clone(),
                });
                self.wait_start()?;
            }
            if to_drive {
                self.block(&p, sid, b, &blocks[b], first_episode)?;
            }
            if b >= 1 && !self.shared.db().has_response(&p.participant, b)? {
                self.likert(&p, b, &blocks[b])?;
            }
            if let Some(next) = blocks.get(b + 1) {
                self.send(&ServerMsg::Break {
                    next_label: next.label.clone(),
                });
                self.wait_start()?;
            }
        }
        self.send(&ServerMsg::Done);
        Ok(())
    }

    fn wait_start(&mut self) -> Result<(), Stop> {
        self.expect(|d, m| match m {
            ClientMsg::Start => Some(()),
            _ => {
                d.error("expected `start`");
                None
            }
        })
    }

    /// The block's episodes from `first` on. An interrupted episode is stored as aborted; the
    /// page is told, and after its `start` the session is rebuilt (the aborted attempt's steps
    /// had reached the filter and the controller) and the episode is driven again.
    fn block(
        &mut self,
        p: &Participant,
        sid: i64,
        b: usize,
        block: &Block,
        first: usize,
    ) -> Result<(), Stop> {
        let (mut session, world) = self.replayed_session(p, b, block, first)?;
        let mut episode = first;
        while episode < block.episodes {
            let eid = self.shared.db().begin_episode(
                sid,
                &p.participant,
                b,
                &block.label,
                block.kind.name(),
                p.number,
                episode,
            )?;
            let result = self.episode(p, b, block, episode, eid, &world, &mut session);
            if result.is_err() {
                self.shared.db().abort_episode(eid)?;
            }
            match result {
                Ok(()) => episode += 1,
                Err(Stop::Interrupted { why, begun }) => {
                    crate::log_line!(
                        "study: {} block {b} episode {episode}: interrupted ({why}); it is driven again",
                        self.who
                    );
                    self.send(&ServerMsg::Interrupted {
                        block: b,
                        label: block.label.clone(),
                        episode,
                        message: format!(
                            "{why}, so this episode was stopped; it will be driven again from its start"
                        ),
                    });
                    self.wait_start()?;
                    // Stopped in its countdown, the episode never reached the session.
                    if begun {
                        session = self.replayed_session(p, b, block, episode)?.0;
                    }
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// The block's session, rebuilt and replayed through its first `first` finished episodes,
    /// and the world it runs in.
    fn replayed_session(
        &mut self,
        p: &Participant,
        b: usize,
        block: &Block,
        first: usize,
    ) -> Result<(Session, World), Stop> {
        let cfg = &self.shared.study.cfg;
        let kind = block.kind;
        let controller = build_controller(cfg, kind, p.number);
        let filter_rng = stream(
            cfg.experiment.seed,
            p.number as u64,
            kind.stream_id(),
            Purpose::Filter,
        );
        let mut session =
            Session::new(cfg, controller, filter_rng).map_err(|e| Stop::Session(e.to_string()))?;
        let world = World::new(&cfg.world);
        let finished = self.shared.db().finished_episodes(&p.participant, b)?;
        for &(episode, eid) in finished.iter().take(first) {
            let log = self.shared.db().replay_steps(eid)?;
            let mut control = session
                .begin_episode(world.reset())
                .map_err(|e| Stop::Session(e.to_string()))?
                .control;
            for (t, (to, action, logged)) in log.iter().enumerate() {
                if control != *logged {
                    crate::log_line!(
                        "study: participant {}: the replay of block {b} episode {episode} step {t} plans another robot \
                         control than the log ({control:?} vs {logged:?})",
                        p.participant
                    );
                }
                // The log is the database's: a step it cannot replay is a bad row there.
                let r = session.step(*to, HumanInput::Grid(*action)).map_err(|e| {
                    Stop::Session(format!(
                        "study database {}: table `steps`, row (episode_id {eid}, step {t}) cannot be replayed: {e}",
                        self.shared.db().path()
                    ))
                })?;
                if let Some(d) = r.next {
                    control = d.control;
                }
            }
            session.end_episode().map_err(|e| Stop::Session(e.to_string()))?;
        }
        Ok((session, world))
    }

    /// One live episode: countdown, then `steps` windows of `step_ms`.
    #[allow(clippy::too_many_arguments)]
    fn episode(
        &mut self,
        p: &Participant,
        b: usize,
        block: &Block,
        episode: usize,
        eid: i64,
        world: &World,
        session: &mut Session,
    ) -> Result<(), Stop> {
        let study = &self.shared.study;
        let cfg = &study.cfg;
        let name = block.kind.name();
        let start = world.reset();
        self.send(&ServerMsg::Episode {
            block: b,
            label: block.label.clone(),
            episode,
            episodes: block.episodes,
            countdown_ms: study.countdown_ms,
            state: start,
        });
        let countdown_end = Instant::now() + Duration::from_millis(study.countdown_ms);
        while let Some((_, m)) = self.next(Some(countdown_end))? {
            if let Some(stop) = left_page(&m, false) {
                return Err(stop);
            }
            match m {
                // A page sends inputs whenever it can (the countdown's are not the episode's),
                // and a double click on Start sends a second `start`.
                ClientMsg::Input { .. } | ClientMsg::EpisodeDone { .. } | ClientMsg::Start => {}
                _ => self.error("unexpected message during the countdown"),
            }
        }
        let mut decision = session
            .begin_episode(start)
            .map_err(|e| Stop::Session(e.to_string()))?;
        let window_ms = study.step_ms as f64;
        let parts = world.substeps.max(1);
        let (steer_max, accel_max) = (world.human.steer_max, world.human.accel_max);
        let mut predictions = PredictionObserver::new(cfg.planner.horizon);
        let mut held = Control::default();
        let mut state = start;
        let mut step = 0;
        let mut t_sent = Instant::now();
        let mut missed = 0;
        self.send(&ServerMsg::Step {
            step,
            state,
            robot_control: decision.control,
            robot_prev: session.robot_held(),
            human_control: Control::default(),
            latency_ms: 0.0,
        });
        let (mut record, errors) = loop {
            // The window of step t: inputs tagged t until step_ms after its message, and not
            // before the client's first input for it (a lagging client is waited for, up to
            // input_grace_ms more; then its last input is held).
            let deadline = t_sent + Duration::from_millis(study.step_ms);
            let grace = deadline + Duration::from_millis(study.input_grace_ms);
            let mut samples: Vec<Sample> = Vec::new();
            let (mut invalid, mut late) = (0, 0);
            let mut truth = None;
            while let Some((at, m)) = self.next(Some(if samples.is_empty() { grace } else { deadline }))? {
                if let Some(stop) = left_page(&m, true) {
                    return Err(stop);
                }
                match m {
                    ClientMsg::Input {
                        step: s,
                        t,
                        steer,
                        accel,
                        truth: tr,
                    } if s == step => {
                        let (c, bad) = clamp_input(steer, accel, steer_max, accel_max);
                        if bad {
                            invalid += 1;
                        }
                        let arrived = at.saturating_duration_since(t_sent).as_secs_f64() * 1e3;
                        let offset = t
                            .filter(|t| t.is_finite())
                            .unwrap_or(arrived)
                            .clamp(0.0, window_ms);
                        samples.push((offset, c));
                        // Only a simulated participant knows its latent state.
                        if let Some(tr) = tr.filter(|_| p.bot) {
                            truth = tr.to_truth();
                        }
                    }
                    ClientMsg::Input { .. } => late += 1,
                    ClientMsg::EpisodeDone { .. } => {}
                    _ => self.error("unexpected message while driving"),
                }
            }
            // Inputs tagged with another step (a lagging page) show that the page runs.
            missed = if samples.is_empty() && late == 0 {
                missed + 1
            } else {
                0
            };
            let max_missed = study.max_missed_steps;
            if max_missed > 0 && missed >= max_missed {
                return Err(Stop::Interrupted {
                    why: format!("no input arrived from the page for {missed} steps in a row"),
                    begun: true,
                });
            }
            let t_close = Instant::now();
            if invalid > 0 {
                self.invalid_inputs += invalid;
                crate::log_line!(
                    "study: participant {} block {b} episode {episode} step {step}: {invalid} input(s) out of range \
                     or not finite, clamped",
                    p.participant
                );
            }
            samples.sort_by(|x, y| x.0.total_cmp(&y.0));
            let means = part_means(held, &samples, window_ms, parts);
            held = samples.last().map_or(held, |s| s.1);
            let mean = overall_mean(&means);
            let observed = advance(world, &state, decision.control, &means);
            let report = session
                .step(observed, HumanInput::Continuous(mean))
                .map_err(|e| Stop::Session(e.to_string()))?;
            let record = StepRecord::from_report(name, p.number, &report, truth);
            predictions.on_step(&StepContext {
                controller: name,
                trial: p.number,
                report: &report,
                truth,
            });
            let (plan_ms, filter_ms, next) = (report.plan_ms, report.filter_ms, report.next);
            // Send first (the next control, or the end), then commit the step.
            let summary = match next {
                Some(d) => {
                    decision = d;
                    let t_next = Instant::now();
                    self.send(&ServerMsg::Step {
                        step: step + 1,
                        state: observed,
                        robot_control: d.control,
                        robot_prev: session.robot_held(),
                        human_control: mean,
                        latency_ms: t_close.elapsed().as_secs_f64() * 1e3,
                    });
                    t_sent = t_next;
                    None
                }
                None => {
                    let summary = session.end_episode().map_err(|e| Stop::Session(e.to_string()))?;
                    self.send(&ServerMsg::EpisodeEnd {
                        episode,
                        state: observed,
                        lane_progress: summary.outcome.lane_progress,
                        merged: summary.outcome.merged,
                        collision: summary.outcome.collision,
                    });
                    Some(summary)
                }
            };
            let extras = StepExtras {
                to: observed,
                input: mean,
                input_samples: samples.len(),
                invalid_inputs: invalid,
                late_inputs: late,
                latency_ms: t_close.elapsed().as_secs_f64() * 1e3,
                plan_ms,
                filter_ms,
            };
            self.shared.db().insert_step(eid, &record, &extras)?;
            let Some(summary) = summary else {
                state = observed;
                step += 1;
                continue;
            };
            predictions.on_episode(&EpisodeContext {
                controller: name,
                trial: p.number,
                summary: &summary,
                truth: None,
            });
            let errors: Vec<_> = predictions
                .errors
                .iter()
                .map(|e| (e.ade_1, e.ade_h, e.fde_h))
                .collect();
            break (
                EpisodeRecord::from_summary(name, p.number, &summary, None),
                errors,
            );
        };
        // A person's episode is committed at once; the page just confirms it.
        if !p.bot {
            self.shared.db().finish_episode(eid, &record, &errors)?;
        }
        // A bot reports its latent state at the end of the episode, and its episode is
        // committed with it in one transaction (without it once the wait is over). A bot that
        // goes, or a server that stops, before the answer leaves the episode to be driven
        // again (aborted, like an episode in flight). Committed first and completed by a
        // second write, a stop between the two kept the finished episode without its φ^GT.
        let wait = Instant::now() + Duration::from_millis(self.shared.study.episode_done_timeout_ms);
        let truth = loop {
            match self.next(Some(wait))? {
                Some((_, ClientMsg::EpisodeDone { truth })) => break truth,
                Some(_) => {}
                None => break None,
            }
        };
        if p.bot {
            record.phi_gt_end = truth.and_then(|t| t.to_truth()).map(|t| t.phi);
            self.shared.db().finish_episode(eid, &record, &errors)?;
        }
        Ok(())
    }

    /// The four Likert items and a comment for block `b`, asked again until valid.
    fn likert(&mut self, p: &Participant, b: usize, block: &Block) -> Result<(), Stop> {
        let ask = ServerMsg::Likert {
            block: b,
            label: block.label.clone(),
            items: LIKERT_ITEMS
                .iter()
                .map(|(id, text)| (id.to_string(), text.to_string()))
                .collect(),
        };
        self.send(&ask);
        let response = self.expect(|d, m| match m {
            ClientMsg::Likert {
                comfort,
                discomfort,
                trust,
                anticipation,
                comment,
            } => {
                let given = [comfort, discomfort, trust, anticipation];
                let mut values = [0u8; 4];
                for (i, (v, (item, _))) in given.iter().zip(LIKERT_ITEMS).enumerate() {
                    match likert_value(item, *v) {
                        Ok(x) => values[i] = x,
                        Err(e) => {
                            d.error(e);
                            d.send(&ask);
                            return None;
                        }
                    }
                }
                let comment: String = comment
                    .unwrap_or_default()
                    .trim()
                    .chars()
                    .take(MAX_COMMENT_CHARS)
                    .collect();
                Some(Response {
                    participant: p.participant.clone(),
                    block: b,
                    label: block.label.clone(),
                    controller: block.kind.name().to_string(),
                    values,
                    comment,
                })
            }
            _ => {
                d.error("expected `likert`");
                None
            }
        })?;
        self.shared.db().insert_response(&response)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_id_is_plain_short_and_begins_with_a_letter_or_a_digit() {
        for id in ["P07", "7", "a.b_c-1", &"x".repeat(64)] {
            assert!(valid_id(id), "{id}");
        }
        for id in [
            "",
            "-A1",
            ".x",
            "_x",
            "=1",
            "+1",
            "@x",
            "a b",
            "é",
            &"x".repeat(65),
        ] {
            assert!(!valid_id(id), "{id}");
        }
        assert!(valid_prefix("bot-"));
        for prefix in ["-bot-", "bot-7", "", "bot 1-"] {
            assert!(!valid_prefix(prefix), "{prefix}");
        }
    }

    #[test]
    fn quoted_client_text_cannot_forge_a_log_line_or_reach_the_terminal() {
        let forged = "x\nstudy: participant P07: database error\u{1b}[2J\u{202e}\0";
        let q = super::quoted_cut(forged, 200);
        assert!(!q.chars().any(|c| c.is_control() || c == '\u{202e}'), "{q:?}");
        assert!(
            q.contains("\\n") && q.contains("\\u{1b}") && q.contains("\\u{202e}"),
            "{q}"
        );
        let long = "é".repeat(500);
        let cut = super::quoted_cut(&long, 200);
        assert_eq!(cut.chars().count(), 201);
        assert!(cut.ends_with('…'));
        assert_eq!(super::quoted_cut("plain", 200), "plain");
    }

    use super::*;
    use crate::StudyOptions;
    use bait::Config;

    /// What the drivers of a one-condition study on a new database in `dir` share.
    fn shared(dir: &std::path::Path) -> Shared {
        let mut cfg = Config::default();
        cfg.experiment.steps = 3;
        let opts = StudyOptions {
            episodes: 1,
            conditions: "scripted-merge".into(),
            ..StudyOptions::default()
        };
        let study = Study::new(cfg, &opts).unwrap();
        let db = StudyDb::open(&dir.join("study.sqlite"), &study.description()).unwrap();
        Shared::new(study, db)
    }

    #[test]
    fn a_fresh_id_handed_out_to_a_connection_not_registered_yet_is_not_handed_out_again() {
        let tmp = tempfile::tempdir().unwrap();
        let shared = shared(tmp.path());
        let (_client, inbox) = std::sync::mpsc::sync_channel(1);
        let (out, _page) = tokio::sync::mpsc::channel(1);
        let d = Driver::new(&shared, inbox, out);
        let registered = |id: &str| shared.db().participant(id).unwrap().is_some();
        shared
            .db()
            .register("bot-0", "f", 30, "no", true, |_| vec!["scripted-merge".into()])
            .unwrap();
        // bot-1 is handed out at `hello`; its driver then waits for the demographics, so the
        // database does not hold it yet, and only the live set says that it is taken.
        assert_eq!(d.fresh_id("bot-").unwrap(), "bot-1");
        assert!(!registered("bot-1"));
        assert_eq!(d.fresh_id("bot-").unwrap(), "bot-2");
        // A person connected under an id of the prefix, not registered either, holds it too.
        shared
            .active
            .lock()
            .unwrap()
            .insert("bot-3".into(), Arc::new(AtomicBool::new(false)));
        assert_eq!(d.fresh_id("bot-").unwrap(), "bot-4");
        // Another prefix's ids are no one's of this one.
        assert_eq!(d.fresh_id("bot-7-").unwrap(), "bot-7-0");
        // bot-1's client leaves before it registers: its id is free again.
        drop(ActiveGuard {
            shared: &shared,
            id: "bot-1".into(),
        });
        assert_eq!(d.fresh_id("bot-").unwrap(), "bot-1");
        assert_eq!(d.fresh_id("bot-").unwrap(), "bot-5");
    }
}
