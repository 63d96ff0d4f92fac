//! The session on its own thread: commands in over a channel, frames out through a shared slot
//! that is only ever locked to swap or clone an `Arc` (the sim never waits on a viewer).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::{Frame, Session, SessionCommand, SessionError};

/// Longest the thread sleeps while paused before it looks at its channel again.
const IDLE_POLL: Duration = Duration::from_millis(50);
/// Shortest interval between two published frames while running: viewers draw at most ~120 Hz,
/// and building a frame per step would cost the sim more than the step itself at 10k steps/s.
const PUBLISH_INTERVAL: Duration = Duration::from_micros(8_333);

/// A running session thread.
#[derive(Debug)]
pub struct SessionHandle {
    commands: Sender<SessionCommand>,
    latest: Arc<Mutex<Arc<Frame>>>,
    steps: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    free_run: Arc<AtomicBool>,
    thread: Option<JoinHandle<Session>>,
}

impl SessionHandle {
    /// Start `session` on a new thread. It paces steps to `speed × real time`, unless
    /// [`SessionHandle::set_free_run`] lets it step as fast as it can (training-style).
    pub fn spawn(session: Session) -> Self {
        let (tx, rx) = mpsc::channel();
        let latest = Arc::new(Mutex::new(session.shared_frame()));
        let steps = Arc::new(AtomicU64::new(session.step_count()));
        let stop = Arc::new(AtomicBool::new(false));
        let free_run = Arc::new(AtomicBool::new(false));
        let thread = {
            let (latest, steps, stop, free_run) = (
                latest.clone(),
                steps.clone(),
                stop.clone(),
                free_run.clone(),
            );
            std::thread::Builder::new()
                .name("mpcrl-session".into())
                .spawn(move || run(session, rx, latest, steps, stop, free_run))
                .ok()
        };
        Self {
            commands: tx,
            latest,
            steps,
            stop,
            free_run,
            thread,
        }
    }

    /// Queue a command for the next step boundary.
    pub fn send(&self, command: SessionCommand) -> Result<(), SessionError> {
        self.commands
            .send(command)
            .map_err(|_| SessionError::Stopped)
    }

    /// The newest frame (cheap: clones an `Arc`).
    pub fn latest(&self) -> Arc<Frame> {
        match self.latest.lock() {
            Ok(slot) => Arc::clone(&slot),
            Err(poisoned) => Arc::clone(&poisoned.into_inner()),
        }
    }

    /// Steps taken so far (read without touching the frame slot).
    pub fn steps(&self) -> u64 {
        self.steps.load(Ordering::Relaxed)
    }

    /// A shared counter of steps taken (stays readable after the handle moves into a viewer).
    pub fn step_counter(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.steps)
    }

    /// Step as fast as possible instead of pacing to real time (true), or pace again (false).
    pub fn set_free_run(&self, free_run: bool) {
        self.free_run.store(free_run, Ordering::Relaxed);
    }

    /// Stop the thread and get the session back (with its full event log).
    pub fn shutdown(mut self) -> Result<Session, SessionError> {
        self.stop.store(true, Ordering::Relaxed);
        let thread = self.thread.take().ok_or(SessionError::Stopped)?;
        thread.join().map_err(|_| SessionError::Stopped)
    }
}

impl Drop for SessionHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn publish(session: &Session, latest: &Mutex<Arc<Frame>>) {
    let frame = session.shared_frame();
    match latest.lock() {
        Ok(mut slot) => *slot = frame,
        Err(poisoned) => *poisoned.into_inner() = frame,
    }
}

fn run(
    mut session: Session,
    rx: Receiver<SessionCommand>,
    latest: Arc<Mutex<Arc<Frame>>>,
    steps: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    free_run: Arc<AtomicBool>,
) -> Session {
    let mut next_step_at = Instant::now();
    let mut last_publish = Instant::now();
    let mut window_start = (Instant::now(), session.step_count());
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        // Drain commands; wait on the channel when idle so pause costs no CPU.
        let fast = free_run.load(Ordering::Relaxed) || session.is_free_run();
        let wait = if session.wants_step() {
            if fast {
                Duration::ZERO
            } else {
                next_step_at.saturating_duration_since(Instant::now())
            }
        } else {
            IDLE_POLL
        };
        let mut got_command = false;
        match rx.recv_timeout(wait) {
            Ok(cmd) => {
                session.submit(cmd);
                got_command = true;
                while let Ok(cmd) = rx.try_recv() {
                    session.submit(cmd);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                if !session.wants_step() {
                    break;
                }
            }
        }
        session.apply_pending();
        let fast = free_run.load(Ordering::Relaxed) || session.is_free_run();
        let due = fast || Instant::now() >= next_step_at;
        if session.wants_step() && due {
            let was_paused = session.is_paused();
            if session.tick() {
                steps.store(session.step_count(), Ordering::Relaxed);
                let period = session.env().control_dt_secs() / f64::from(session.speed().max(1e-3));
                next_step_at = if was_paused {
                    Instant::now()
                } else {
                    next_step_at.max(Instant::now() - Duration::from_secs_f64(period))
                        + Duration::from_secs_f64(period)
                };
                let elapsed = window_start.0.elapsed();
                if elapsed >= Duration::from_secs(1) {
                    let sim = (session.step_count() - window_start.1) as f64
                        * session.env().control_dt_secs();
                    session.set_measured_speed((sim / elapsed.as_secs_f64()) as f32);
                    window_start = (Instant::now(), session.step_count());
                }
                // Always publish single steps and paced runs at low rates; throttle fast runs.
                let interval = PUBLISH_INTERVAL.max(Duration::from_secs_f64(
                    session.env().min_publish_interval_secs().max(0.0),
                ));
                if was_paused || !session.wants_step() || last_publish.elapsed() >= interval {
                    publish(&session, &latest);
                    last_publish = Instant::now();
                }
            }
        } else if got_command {
            publish(&session, &latest);
            if !session.wants_step() {
                window_start = (Instant::now(), session.step_count());
            }
        }
    }
    publish(&session, &latest);
    session
}
