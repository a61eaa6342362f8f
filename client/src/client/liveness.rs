//! Is the daemon there? What a [`super::Client`] concludes from what it receives: messages
//! keep a daemon "up"; a silence of [`super::ClientBuilder::silence`], or its publishing
//! process found dead (or gone) by iceoryx2, makes it "gone"; the next message makes it "back";
//! a status with another pid means another daemon process ("restarted").
//!
//! Pure bookkeeping, no iceoryx2: the client feeds it what it received and what it found, and
//! takes the events and the "open the label table again" decisions it returns.

pub use crate::transport::detections::PublisherLiveness as Publisher;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Silence after which the client also asks iceoryx2 whether the daemon's process is alive
/// (status comes 5 times a second, detections 30 times: 100 ms without either is unusual).
pub const DEAD_CHECK_AFTER: Duration = Duration::from_millis(100);
/// How often, at most, the client asks iceoryx2 (a few system calls each time).
pub const DEAD_CHECK_EVERY: Duration = Duration::from_millis(100);

/// Why the client considers the daemon gone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GoneReason {
    /// Neither detections nor status for the configured silence (a hung, stopped or
    /// overloaded daemon; or one that died in a way iceoryx2 cannot see).
    Silent,
    /// The process that published the detections died without withdrawing its services
    /// (killed, crashed): iceoryx2 sees its node dead.
    Died,
    /// No process publishes the detections any more: the daemon withdrew its services (it
    /// stopped normally).
    Stopped,
}

/// The daemon as the client sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DaemonState {
    /// Messages arrive.
    Up,
    /// See [`GoneReason`]; the client resumes by itself when messages arrive again.
    Gone(GoneReason),
}

/// A change in the daemon's state (what [`super::Client::next`] returns besides detections).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    Gone {
        reason: GoneReason,
        /// Since the last message.
        silent_for: Duration,
    },
    Back,
    Restarted {
        pid: u32,
    },
}

pub struct Liveness {
    silence: Duration,
    state: DaemonState,
    last_activity: Instant,
    last_check: Option<Instant>,
    /// The pid in the last status (None until one arrived).
    pid: Option<u32>,
    last_sequence: Option<u64>,
    /// The label table was opened again for a restart that no status has confirmed yet (so a
    /// status with a new pid need not open it once more).
    reopened_unconfirmed: bool,
    /// The detections' sequence went down (a new daemon) and no status has arrived since: the
    /// next status is a restart even if no earlier status told the old daemon's pid.
    sequence_restarted: bool,
    /// The first pid was learned from a status that came after detections without one: if the
    /// next detections' sequence goes down, that status was already the new daemon's.
    adopted_in_gap: bool,
    changes: VecDeque<Change>,
}

impl Liveness {
    pub fn new(silence: Duration, now: Instant) -> Self {
        Liveness {
            silence,
            state: DaemonState::Up,
            last_activity: now,
            last_check: None,
            pid: None,
            last_sequence: None,
            reopened_unconfirmed: false,
            sequence_restarted: false,
            adopted_in_gap: false,
            changes: VecDeque::new(),
        }
    }

    pub fn state(&self) -> DaemonState {
        self.state
    }

    pub fn pid(&self) -> Option<u32> {
        self.pid
    }

    pub fn set_silence(&mut self, silence: Duration) {
        self.silence = silence;
    }

    /// The oldest change not yet handed out.
    pub fn pop(&mut self) -> Option<Change> {
        self.changes.pop_front()
    }

    /// A message arrived: back if gone. True if the label table must be opened again.
    fn activity(&mut self, now: Instant) -> bool {
        self.last_activity = now;
        if matches!(self.state, DaemonState::Gone(_)) {
            self.state = DaemonState::Up;
            self.changes.push_back(Change::Back);
            // Maybe another daemon: its label table is to be taken from a new subscriber
            // (history 1), whatever the old subscriber already consumed.
            return true;
        }
        false
    }

    /// A status message with `pid` arrived. True if the label table must be opened again.
    pub fn on_status(&mut self, pid: u32, now: Instant) -> bool {
        let mut reopen = self.activity(now);
        let restarted = match self.pid {
            Some(p) => p != pid,
            // No status from the old daemon was seen (it was killed before its first one
            // reached us), but its detections were, and the sequence started again.
            None => self.sequence_restarted,
        };
        if restarted {
            self.changes.push_back(Change::Restarted { pid });
            // Sequence numbers start again with the new daemon: do not compare its first
            // ones with the old daemon's.
            self.last_sequence = None;
            reopen |= !self.reopened_unconfirmed;
        }
        self.adopted_in_gap = self.pid.is_none() && self.last_sequence.is_some();
        self.pid = Some(pid);
        self.sequence_restarted = false;
        // This status is the confirmation (same pid: the same daemon; another: handled above).
        self.reopened_unconfirmed = false;
        reopen
    }

    /// A detections message with `sequence` arrived. True if the label table must be opened
    /// again.
    pub fn on_detections(&mut self, sequence: u64, now: Instant) -> bool {
        let mut reopen = self.activity(now);
        // Sequence numbers only increase within one daemon: a smaller one is a new daemon
        // whose status has not arrived yet.
        if self.last_sequence.is_some_and(|last| sequence <= last) {
            reopen = true;
            match self.pid {
                // The status that gave us the pid came between the two daemons' detections.
                Some(pid) if self.adopted_in_gap => {
                    self.changes.push_back(Change::Restarted { pid });
                }
                _ => self.sequence_restarted = true,
            }
        }
        self.adopted_in_gap = false;
        self.last_sequence = Some(sequence);
        if reopen {
            self.reopened_unconfirmed = true;
        }
        reopen
    }

    /// Nothing arrived: is the daemon gone? `publisher` asks iceoryx2 (called at most every
    /// [`DEAD_CHECK_EVERY`], once [`DEAD_CHECK_AFTER`] passed without a message).
    pub fn check(&mut self, now: Instant, publisher: impl FnOnce() -> Publisher) {
        if self.state != DaemonState::Up {
            return;
        }
        let silent_for = now.saturating_duration_since(self.last_activity);
        let reason = if silent_for >= self.silence {
            Some(GoneReason::Silent)
        } else if silent_for >= DEAD_CHECK_AFTER
            && self
                .last_check
                .is_none_or(|t| now.saturating_duration_since(t) >= DEAD_CHECK_EVERY)
        {
            self.last_check = Some(now);
            match publisher() {
                Publisher::Alive => None,
                Publisher::Dead => Some(GoneReason::Died),
                Publisher::None => Some(GoneReason::Stopped),
            }
        } else {
            None
        };
        if let Some(reason) = reason {
            self.state = DaemonState::Gone(reason);
            self.changes.push_back(Change::Gone { reason, silent_for });
        }
    }

    /// When [`Liveness::check`] has something to decide next (a waiting client wakes up then).
    pub fn next_check_at(&self, now: Instant) -> Option<Instant> {
        if self.state != DaemonState::Up {
            return None;
        }
        let gone_at = self.last_activity + self.silence;
        let probe_at = (self.last_activity + DEAD_CHECK_AFTER).max(
            self.last_check
                .map_or(now, |t| t + DEAD_CHECK_EVERY)
                .max(now),
        );
        Some(gone_at.min(probe_at))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Duration = Duration::from_millis(1000);

    fn ms(t0: Instant, n: u64) -> Instant {
        t0 + Duration::from_millis(n)
    }

    #[test]
    fn silence_makes_gone_and_a_message_makes_back() {
        let t0 = Instant::now();
        let mut l = Liveness::new(S, t0);
        l.on_status(7, ms(t0, 10));
        l.check(ms(t0, 500), || Publisher::Alive);
        assert_eq!(l.state(), DaemonState::Up);
        l.check(ms(t0, 1009), || Publisher::Alive);
        assert_eq!(
            l.state(),
            DaemonState::Up,
            "1 s after the last message, not before"
        );
        l.check(ms(t0, 1010), || Publisher::Alive);
        assert_eq!(l.state(), DaemonState::Gone(GoneReason::Silent));
        assert_eq!(
            l.pop(),
            Some(Change::Gone {
                reason: GoneReason::Silent,
                silent_for: S
            })
        );
        // Reported once.
        l.check(ms(t0, 3000), || Publisher::Dead);
        assert_eq!(l.pop(), None);
        // The same daemon again (same pid): back, the table opened again, no restart.
        assert!(l.on_status(7, ms(t0, 4000)));
        assert_eq!(l.pop(), Some(Change::Back));
        assert_eq!(l.pop(), None);
        assert_eq!(l.state(), DaemonState::Up);
    }

    #[test]
    fn a_dead_or_absent_publisher_is_gone_before_the_silence() {
        let t0 = Instant::now();
        let mut l = Liveness::new(S, t0);
        l.on_detections(1, t0);
        let mut asked = 0;
        l.check(ms(t0, 50), || {
            asked += 1;
            Publisher::Dead
        });
        assert_eq!(asked, 0, "not asked within 100 ms of a message");
        l.check(ms(t0, 120), || {
            asked += 1;
            Publisher::Alive
        });
        l.check(ms(t0, 150), || {
            asked += 1;
            Publisher::Dead
        });
        assert_eq!(asked, 1, "asked at most every 100 ms");
        assert_eq!(l.state(), DaemonState::Up);
        l.check(ms(t0, 220), || Publisher::Dead);
        assert_eq!(l.state(), DaemonState::Gone(GoneReason::Died));
        let mut l = Liveness::new(S, t0);
        l.check(ms(t0, 200), || Publisher::None);
        assert_eq!(l.state(), DaemonState::Gone(GoneReason::Stopped));
    }

    #[test]
    fn a_new_pid_is_a_restart_reported_once() {
        let t0 = Instant::now();
        let mut l = Liveness::new(S, t0);
        assert!(!l.on_status(7, t0), "the first pid is adopted");
        assert!(!l.on_detections(100, ms(t0, 1)));
        assert!(!l.on_status(7, ms(t0, 2)));
        assert_eq!(l.pop(), None);
        // A restart faster than the silence: the new status comes first.
        assert!(l.on_status(8, ms(t0, 3)), "open the table again");
        assert_eq!(l.pop(), Some(Change::Restarted { pid: 8 }));
        // The new daemon's sequence starts at 0: not a second restart.
        assert!(!l.on_detections(0, ms(t0, 4)));
        assert!(!l.on_status(8, ms(t0, 5)));
        assert_eq!(l.pop(), None);
        assert_eq!(l.pid(), Some(8));
    }

    #[test]
    fn detections_of_a_new_daemon_before_its_status() {
        let t0 = Instant::now();
        let mut l = Liveness::new(S, t0);
        l.on_status(7, t0);
        l.on_detections(500, ms(t0, 1));
        // The new daemon's first message arrives before its status: the sequence went down.
        assert!(
            l.on_detections(0, ms(t0, 2)),
            "open the table again at once"
        );
        assert_eq!(l.pop(), None, "no restart event without the pid");
        // Its status: the restart, without opening the table a second time.
        assert!(!l.on_status(9, ms(t0, 3)));
        assert_eq!(l.pop(), Some(Change::Restarted { pid: 9 }));
        // A later restart of that daemon opens it again.
        assert!(l.on_status(10, ms(t0, 4)));
    }

    #[test]
    fn a_restart_is_reported_when_the_old_daemon_never_sent_a_status() {
        let t0 = Instant::now();
        let mut l = Liveness::new(S, t0);
        // The first daemon's detections, then it dies before any status of it arrived.
        l.on_detections(40, t0);
        l.on_detections(41, ms(t0, 1));
        // The new daemon: its sequence starts again, then its status.
        assert!(l.on_detections(0, ms(t0, 2)));
        assert!(!l.on_status(9, ms(t0, 3)));
        assert_eq!(l.pop(), Some(Change::Restarted { pid: 9 }));
        assert_eq!(l.pid(), Some(9));
        // The new daemon's status arrives before its detections (and none of the old one's did).
        let mut l = Liveness::new(S, t0);
        l.on_detections(40, t0);
        assert!(!l.on_status(9, ms(t0, 1)));
        assert_eq!(l.pop(), None, "not known yet to be another daemon");
        assert!(l.on_detections(0, ms(t0, 2)));
        assert_eq!(l.pop(), Some(Change::Restarted { pid: 9 }));
        assert!(!l.on_detections(1, ms(t0, 3)));
        assert!(!l.on_status(9, ms(t0, 4)));
        assert_eq!(l.pop(), None, "reported once");
        // A first status without any sign of a restart is just adopted.
        let mut l = Liveness::new(S, t0);
        l.on_detections(40, t0);
        assert!(!l.on_status(7, ms(t0, 1)));
        assert_eq!(l.pop(), None);
    }

    #[test]
    fn killed_and_started_again_gone_back_restarted() {
        let t0 = Instant::now();
        let mut l = Liveness::new(S, t0);
        l.on_status(7, t0);
        l.on_detections(500, t0);
        l.check(ms(t0, 150), || Publisher::Dead);
        assert!(matches!(
            l.pop(),
            Some(Change::Gone {
                reason: GoneReason::Died,
                ..
            })
        ));
        // The new daemon's detections first, then its status.
        assert!(l.on_detections(0, ms(t0, 5000)));
        assert_eq!(l.pop(), Some(Change::Back));
        assert!(!l.on_status(8, ms(t0, 5001)));
        assert_eq!(l.pop(), Some(Change::Restarted { pid: 8 }));
        assert_eq!(l.pop(), None);
    }

    #[test]
    fn wakes_up_when_there_is_something_to_decide() {
        let t0 = Instant::now();
        let mut l = Liveness::new(S, t0);
        assert_eq!(l.next_check_at(t0), Some(ms(t0, 100)));
        l.check(ms(t0, 100), || Publisher::Alive);
        assert_eq!(l.next_check_at(ms(t0, 100)), Some(ms(t0, 200)));
        l.set_silence(Duration::from_millis(150));
        assert_eq!(l.next_check_at(ms(t0, 100)), Some(ms(t0, 150)));
        l.check(ms(t0, 150), || Publisher::Alive);
        assert_eq!(
            l.next_check_at(ms(t0, 150)),
            None,
            "gone: nothing to decide"
        );
    }
}
