//! The control service's requests, served without ever holding up the supervisor (whose
//! watchdog pings and status must keep their schedule, however slow a change is to check).
//!
//! - A GET is answered at once, from the configuration in force.
//! - A SET is queued to the changes thread, which checks one change at a time, in order of
//!   arrival ([`Shared::check_set`]: model files loaded, a trial on a recent frame). A change
//!   that passed is applied by the supervisor, and only if its caller is still waiting for the
//!   answer and [`SET_DEADLINE`] has not passed since it arrived; then it is answered at once.
//!   A caller that stopped waiting (its own timeout, Ctrl-C) has withdrawn its change: it is
//!   never applied, and its check is called off. A change not decided within the deadline is
//!   refused, saying so, before its caller gives up (`xtiond set` waits 15 s, the page 12 s).
//!   So a caller told "refused" or "timed out" can rely on nothing having changed.

use super::change::Checked;
use super::shared::Shared;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use xtiond_client::transport::control::{ControlServer, Incoming, OP_GET, OP_SET};
use xtiond_client::transport::IpcError;

/// A SET must be decided within this long of its arrival, or it is refused without being
/// applied. Below the shortest wait of the daemon's own callers (the page, 12 s; `xtiond
/// set`, 15 s), so their answer always comes; a caller that waits less withdraws its change
/// by giving up.
pub const SET_DEADLINE: Duration = Duration::from_secs(10);

/// A change for the changes thread.
struct Job {
    id: u64,
    text: String,
    deadline: Instant,
    /// Set by the supervisor once the caller stopped waiting or the deadline passed.
    called_off: Arc<AtomicBool>,
}

/// What the changes thread made of a job.
enum Outcome {
    /// Refused: the reason, and whether the check was called off (the supervisor knows why).
    Refused { reason: String, called_off: bool },
    /// Checked and ready: the supervisor applies it (or not) and then signals `done`, so the
    /// next change is checked against the configuration that is then in force.
    Ready {
        checked: Box<Checked>,
        done: SyncSender<()>,
    },
}

/// A SET waiting for its outcome.
struct Pending {
    id: u64,
    request: Incoming,
    text: String,
    deadline: Instant,
    /// Changes queued before it when it arrived.
    ahead: usize,
    called_off: Arc<AtomicBool>,
}

/// The control service's server end and the queue of changes being checked.
pub struct Control {
    server: ControlServer,
    pending: Vec<Pending>,
    next_id: u64,
    jobs: Option<Sender<Job>>,
    outcomes: Receiver<(u64, Outcome)>,
    /// Outcomes that came while [`Control::idle`] waited, decided at the next poll.
    early: Vec<(u64, Outcome)>,
    thread: Option<JoinHandle<()>>,
}

impl Control {
    /// Serve `server`'s requests; starts the changes thread.
    pub fn new(server: ControlServer, shared: Arc<Shared>) -> Result<Control, super::DaemonError> {
        let (jobs, job_rx) = channel::<Job>();
        let (out_tx, outcomes) = channel();
        let thread = std::thread::Builder::new()
            .name("xtiond-changes".into())
            .spawn(move || check_changes(&shared, job_rx, out_tx))
            .map_err(|e| super::DaemonError::Spawn("changes", e))?;
        Ok(Control {
            server,
            pending: Vec::new(),
            next_id: 0,
            jobs: Some(jobs),
            outcomes,
            early: Vec::new(),
            thread: Some(thread),
        })
    }

    /// Answer what can be answered now: new GETs, SETs whose check has ended. Never waits.
    pub fn poll(&mut self, shared: &Shared) -> Result<(), IpcError> {
        while let Some(req) = self.server.receive()? {
            let version = shared.config_version.load(Ordering::SeqCst);
            match req.op() {
                OP_GET => {
                    let (ok, text) = get(shared, &req.text());
                    answer(req, ok, version, &text);
                }
                OP_SET => self.queue(req),
                other => answer(req, false, version, &format!("unknown control op {other}")),
            }
        }
        // Callers that stopped waiting, changes past their deadline: their checks end.
        let now = Instant::now();
        for p in &self.pending {
            if now >= p.deadline || !p.request.is_connected() {
                p.called_off.store(true, Ordering::SeqCst);
            }
        }
        let early = std::mem::take(&mut self.early);
        let more = std::iter::from_fn(|| self.outcomes.try_recv().ok()).collect::<Vec<_>>();
        for (id, outcome) in early.into_iter().chain(more) {
            let Some(i) = self.pending.iter().position(|p| p.id == id) else {
                continue;
            };
            let p = self.pending.remove(i);
            decide(shared, p, outcome);
        }
        // A change whose check never ended (the changes thread failed): refused once its
        // deadline is well past, so no caller waits for nothing. Its outcome, if it comes, is
        // dropped unapplied.
        let grace = now.checked_sub(Duration::from_secs(1)).unwrap_or(now);
        while let Some(i) = self.pending.iter().position(|p| p.deadline < grace) {
            let p = self.pending.remove(i);
            let why = withdrawn(shared, &p)
                .unwrap_or_else(|| "not applied: its check never ended".into());
            tracing::warn!(
                "parameters not changed ({}): {why}",
                p.text.replace('\n', ", ")
            );
            let version = shared.config_version.load(Ordering::SeqCst);
            answer(p.request, false, version, &why);
        }
        Ok(())
    }

    /// Wait up to `d` (the supervisor's pause between rounds), returning at once when a
    /// change's check ends, so that it is applied and answered without waiting for the round.
    pub fn idle(&mut self, d: Duration) {
        if self.pending.is_empty() {
            std::thread::sleep(d);
            return;
        }
        if let Ok(o) = self.outcomes.recv_timeout(d) {
            self.early.push(o);
        }
    }

    fn queue(&mut self, request: Incoming) {
        let id = self.next_id;
        self.next_id += 1;
        let text = request.text();
        let deadline = Instant::now() + SET_DEADLINE;
        let called_off = Arc::new(AtomicBool::new(false));
        let job = Job {
            id,
            text: text.clone(),
            deadline,
            called_off: called_off.clone(),
        };
        self.pending.push(Pending {
            id,
            request,
            text,
            deadline,
            ahead: self.pending.len(),
            called_off,
        });
        if let Some(j) = &self.jobs {
            let _ = j.send(job);
        }
    }

    /// The daemon stops: every change not decided yet is refused, and the changes thread ends.
    pub fn close(mut self, shared: &Shared) {
        self.jobs = None;
        for p in &self.pending {
            p.called_off.store(true, Ordering::SeqCst);
        }
        let version = shared.config_version.load(Ordering::SeqCst);
        for p in self.pending.drain(..) {
            answer(
                p.request,
                false,
                version,
                "not applied: the daemon is stopping",
            );
        }
        // Outcomes still coming are dropped with the receiver: a checked change waiting to be
        // applied sees its `done` sender gone and the thread moves on to its end.
        drop(std::mem::replace(&mut self.outcomes, channel().1));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Send an answer; a caller gone meanwhile is no error of the daemon's.
fn answer(req: Incoming, ok: bool, version: u64, text: &str) {
    if req.is_connected() {
        if let Err(e) = req.respond(ok, version, text) {
            tracing::debug!("a control answer could not be sent: {e}");
        }
    }
}

fn get(shared: &Shared, key: &str) -> (bool, String) {
    let key = key.trim();
    match shared
        .config()
        .get(if key.is_empty() { None } else { Some(key) })
    {
        Ok(v) => (true, v),
        Err(e) => (false, e.to_string()),
    }
}

/// Why a pending change is not applied, if it must not be (checked now, on the supervisor).
fn withdrawn(shared: &Shared, p: &Pending) -> Option<String> {
    if shared.stopping() {
        return Some("not applied: the daemon is stopping".into());
    }
    if !p.request.is_connected() {
        return Some("not applied: its caller stopped waiting for the answer".into());
    }
    if Instant::now() >= p.deadline {
        return Some(format!(
            "not applied: it could not be decided within {} s of its arrival ({} earlier \
             change{} {} being checked); nothing changed, try again",
            SET_DEADLINE.as_secs(),
            p.ahead,
            if p.ahead == 1 { "" } else { "s" },
            if p.ahead == 1 { "was" } else { "were" },
        ));
    }
    None
}

/// Apply (or not) a change whose check ended, and answer its caller.
fn decide(shared: &Shared, p: Pending, outcome: Outcome) {
    let version = shared.config_version.load(Ordering::SeqCst);
    match outcome {
        Outcome::Refused { reason, called_off } => {
            let reason = match (called_off, withdrawn(shared, &p)) {
                (true, Some(why)) => why,
                _ => reason,
            };
            if reason.starts_with("not applied") {
                tracing::warn!(
                    "parameters not changed ({}): {reason}",
                    p.text.replace('\n', ", ")
                );
            }
            answer(p.request, false, version, &reason);
        }
        Outcome::Ready { checked, done } => {
            // The last look, here where the answer is sent: a change whose caller gave up
            // is never applied.
            if let Some(why) = withdrawn(shared, &p) {
                drop(checked);
                let _ = done.send(());
                tracing::warn!(
                    "parameters not changed ({}): {why}",
                    p.text.replace('\n', ", ")
                );
                answer(p.request, false, version, &why);
                return;
            }
            let cfg = checked.next.clone();
            let v = shared.apply(*checked);
            let _ = done.send(());
            let mut out = String::new();
            for line in p.text.lines().filter(|l| l.contains('=')) {
                let k = line.split('=').next().unwrap_or("").trim();
                out.push_str(&format!("{k} = {}\n", cfg.get(Some(k)).unwrap_or_default()));
            }
            tracing::info!(
                version = v,
                "parameters changed: {}",
                p.text.replace('\n', ", ")
            );
            answer(p.request, true, v, &out);
        }
    }
}

/// The changes thread: one change at a time, in order of arrival, each ending when it is
/// decided, called off, or the daemon stops.
fn check_changes(shared: &Shared, jobs: Receiver<Job>, outcomes: Sender<(u64, Outcome)>) {
    let _span = tracing::info_span!("changes").entered();
    while let Ok(job) = jobs.recv() {
        let _one = shared.change_lock();
        let off = || {
            job.called_off.load(Ordering::SeqCst)
                || Instant::now() >= job.deadline
                || shared.stopping()
        };
        let outcome = if off() {
            Outcome::Refused {
                reason: "not checked: called off".into(),
                called_off: true,
            }
        } else {
            match shared.check_set(&job.text, &off) {
                Ok(checked) => {
                    let (done, wait) = sync_channel(1);
                    let ready = Outcome::Ready {
                        checked: Box::new(checked),
                        done,
                    };
                    if outcomes.send((job.id, ready)).is_err() {
                        return;
                    }
                    // Applied (or not) before the next change is checked against what is
                    // then in force; an error means the supervisor dropped it (stopping).
                    let _ = wait.recv_timeout(SET_DEADLINE + Duration::from_secs(5));
                    continue;
                }
                Err(reason) => Outcome::Refused {
                    reason,
                    called_off: off(),
                },
            }
        };
        if outcomes.send((job.id, outcome)).is_err() {
            return;
        }
    }
}
