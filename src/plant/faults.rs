//! The bus-fault schedule applied to the emulator's outgoing frames.
//!
//! Pipeline for each frame the emulator generates, in this order: `stop` (not generated, its
//! counter does not advance) -> `jump-counter` (the counter skips ahead) -> `freeze-counter`
//! (encoded with the frozen value, valid CRC) -> `raw-value` (a signal's raw bits replaced,
//! CRC recomputed) -> `corrupt-crc` (CRC byte inverted) -> `wrong-dlc` (truncated or zero-padded) -> `drop`
//! (lost after its counter was used) -> `delay` (held back, order within a message kept).
//! The foreign sender is separate: ACTUATOR_CMD frames from this node.

use tracing::info;

use super::prng::Pcg32;
use super::scenario::{secs_to_ns, Fault, TARGET_MESSAGES};
use crate::can::Frame;

/// Index of one of the emulator's own messages, in [`TARGET_MESSAGES`] order.
pub type Slot = usize;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Action {
    Stop,
    Drop(f64),
    Freeze,
    Jump(u8),
    Raw(i64),
    CorruptCrc,
    WrongDlc(Option<u8>),
    Delay(u64),
}

#[derive(Clone, Debug, PartialEq)]
struct Window {
    start_ns: u64,
    end_ns: u64,
    targets: [bool; 3],
    action: Action,
    kind: &'static str,
    message: String,
    /// The signal of a raw-value fault (empty for the other kinds).
    signal: String,
    was_active: bool,
}

impl Window {
    fn covers(&self, slot: Slot, t_ns: u64) -> bool {
        self.targets[slot] && self.start_ns <= t_ns && t_ns < self.end_ns
    }
}

/// A foreign sender of ACTUATOR_CMD.
#[derive(Clone, Debug, PartialEq)]
pub struct Foreign {
    start_ns: u64,
    end_ns: u64,
    period_ns: u64,
    next_ns: u64,
    /// THROTTLE_PCT sent.
    pub throttle_pct: f64,
    /// BRAKE_PCT sent.
    pub brake_pct: f64,
    /// ACTIVE sent.
    pub active: bool,
}

/// Counts of what the faults did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// Frames not generated (stop).
    pub stopped: u64,
    /// Frames lost (drop).
    pub dropped: u64,
    /// Frames sent with a frozen counter (the first of a window included).
    pub frozen: u64,
    /// Frames sent with a counter that skipped ahead (jump-counter).
    pub jumped: u64,
    /// Frames sent with a replaced raw signal value (raw-value).
    pub raw_values: u64,
    /// Frames sent with an inverted CRC.
    pub corrupted_crc: u64,
    /// Frames sent with a wrong length.
    pub wrong_dlc: u64,
    /// Frames delayed.
    pub delayed: u64,
    /// Delayed frames still queued when the run ended (never sent).
    pub delayed_discarded: u64,
    /// Foreign ACTUATOR_CMD frames generated.
    pub foreign: u64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Queued {
    due_ns: u64,
    seq: u64,
    frame: Frame,
}

/// The fault schedule's state.
#[derive(Clone, Debug)]
pub struct Faults {
    windows: Vec<Window>,
    foreign: Vec<Foreign>,
    rng: Pcg32,
    frozen: [Option<u8>; 3],
    /// What jump-counter windows added to each message's counter so far.
    jump_offset: [u16; 3],
    queue: Vec<Queued>,
    last_due: [u64; 3],
    seq: u64,
    stats: FaultStats,
}

impl Faults {
    /// The schedule of `faults`; drops draw from a generator seeded with `seed`.
    pub fn new(faults: &[Fault], seed: u64) -> Self {
        let mut windows = Vec::new();
        let mut foreign = Vec::new();
        for f in faults {
            let (start_s, duration_s) = f.window_s();
            let start_ns = secs_to_ns(start_s);
            let end_ns = start_ns.saturating_add(secs_to_ns(duration_s));
            let action = match f {
                Fault::Stop { .. } => Action::Stop,
                Fault::Drop { fraction, .. } => Action::Drop(*fraction),
                Fault::FreezeCounter { .. } => Action::Freeze,
                Fault::JumpCounter { step, .. } => Action::Jump(*step),
                Fault::RawValue { raw, .. } => Action::Raw(*raw),
                Fault::CorruptCrc { .. } => Action::CorruptCrc,
                Fault::WrongDlc { dlc, .. } => Action::WrongDlc(*dlc),
                Fault::Delay { delay_ms, .. } => Action::Delay(secs_to_ns(delay_ms * 1e-3)),
                Fault::ForeignSender {
                    throttle_pct,
                    brake_pct,
                    active,
                    rate_hz,
                    ..
                } => {
                    foreign.push(Foreign {
                        start_ns,
                        end_ns,
                        period_ns: secs_to_ns(1.0 / rate_hz).max(1),
                        next_ns: start_ns,
                        throttle_pct: *throttle_pct,
                        brake_pct: *brake_pct,
                        active: *active,
                    });
                    continue;
                }
            };
            let message = f.message().unwrap_or("all").to_string();
            let targets = TARGET_MESSAGES.map(|m| message == "all" || message == m);
            let signal = match f {
                Fault::RawValue { signal, .. } => signal.clone(),
                _ => String::new(),
            };
            windows.push(Window {
                start_ns,
                end_ns,
                targets,
                action,
                kind: f.kind_name(),
                message,
                signal,
                was_active: false,
            });
        }
        Faults {
            windows,
            foreign,
            rng: Pcg32::new(seed, 0x6661_756c_7473), // stream "faults"
            frozen: [None; 3],
            jump_offset: [0; 3],
            queue: Vec::new(),
            last_due: [0; 3],
            seq: 0,
            stats: FaultStats::default(),
        }
    }

    /// Logs faults that started or ended by `t_ns`.
    pub fn log_transitions(&mut self, t_ns: u64) {
        for w in &mut self.windows {
            let active = w.start_ns <= t_ns && t_ns < w.end_ns;
            if active != w.was_active {
                w.was_active = active;
                let what = if active { "begins" } else { "ends" };
                info!(t_s = t_ns as f64 * 1e-9, kind = w.kind, message = %w.message, "fault {what}");
            }
        }
    }

    fn any(&self, slot: Slot, t_ns: u64, pred: impl Fn(&Action) -> bool) -> bool {
        self.windows
            .iter()
            .any(|w| w.covers(slot, t_ns) && pred(&w.action))
    }

    /// True when `slot` is stopped at `t_ns` (counted).
    pub fn stopped(&mut self, slot: Slot, t_ns: u64) -> bool {
        let s = self.any(slot, t_ns, |a| *a == Action::Stop);
        if s {
            self.stats.stopped += 1;
        }
        s
    }

    /// The counter to send: `natural` plus what jump windows added (modulo `modulus`, the
    /// message's counter range), or the value frozen at the start of a freeze window.
    pub fn counter(&mut self, slot: Slot, t_ns: u64, natural: u8, modulus: u16) -> u8 {
        let m = modulus.max(1);
        let jump = self.windows.iter().find_map(|w| match w.action {
            Action::Jump(step) if w.covers(slot, t_ns) => Some(step),
            _ => None,
        });
        if let Some(step) = jump {
            self.jump_offset[slot] = (self.jump_offset[slot] + u16::from(step) - 1) % m;
            self.stats.jumped += 1;
        }
        let natural = ((u16::from(natural) + self.jump_offset[slot]) % m) as u8;
        if self.any(slot, t_ns, |a| *a == Action::Freeze) {
            self.stats.frozen += 1;
            *self.frozen[slot].get_or_insert(natural)
        } else {
            self.frozen[slot] = None;
            natural
        }
    }

    /// The `(signal, raw)` of a raw-value window covering `slot` at `t_ns`.
    pub fn raw_value(&self, slot: Slot, t_ns: u64) -> Option<(&str, i64)> {
        self.windows.iter().find_map(|w| match w.action {
            Action::Raw(raw) if w.covers(slot, t_ns) => Some((w.signal.as_str(), raw)),
            _ => None,
        })
    }

    /// Counts one frame sent with a replaced raw value.
    pub fn count_raw_value(&mut self) {
        self.stats.raw_values += 1;
    }

    /// Applies CRC corruption and wrong length to an encoded frame.
    pub fn mangle(
        &mut self,
        slot: Slot,
        t_ns: u64,
        frame: Frame,
        crc_byte: Option<usize>,
    ) -> Frame {
        let mut f = frame;
        if let Some(b) = crc_byte.filter(|b| *b < f.len()) {
            if self.any(slot, t_ns, |a| *a == Action::CorruptCrc) {
                f.data_mut()[b] ^= 0xFF;
                self.stats.corrupted_crc += 1;
            }
        }
        let dlc = self.windows.iter().find_map(|w| match w.action {
            Action::WrongDlc(d) if w.covers(slot, t_ns) => Some(d),
            _ => None,
        });
        if let Some(d) = dlc {
            let n = usize::from(d.unwrap_or(f.len().saturating_sub(1) as u8)).min(8);
            let mut data = [0u8; 8];
            let keep = n.min(f.len());
            data[..keep].copy_from_slice(&f.data()[..keep]);
            if let Ok(g) = Frame::new(f.id(), f.is_extended(), &data[..n]) {
                f = g;
                self.stats.wrong_dlc += 1;
            }
        }
        f
    }

    /// True when the frame is lost (drawn only while a drop window covers it).
    pub fn dropped(&mut self, slot: Slot, t_ns: u64) -> bool {
        let p = self
            .windows
            .iter()
            .filter(|w| w.covers(slot, t_ns))
            .filter_map(|w| match w.action {
                Action::Drop(p) => Some(p),
                _ => None,
            })
            .fold(0.0f64, f64::max);
        if p <= 0.0 {
            return false;
        }
        let lost = self.rng.next_f64() < p;
        if lost {
            self.stats.dropped += 1;
        }
        lost
    }

    /// Queues a frame generated at `t_ns` for sending after any active delay.
    pub fn enqueue(&mut self, slot: Slot, t_ns: u64, frame: Frame) {
        let delay = self
            .windows
            .iter()
            .filter(|w| w.covers(slot, t_ns))
            .filter_map(|w| match w.action {
                Action::Delay(d) => Some(d),
                _ => None,
            })
            .max()
            .unwrap_or(0);
        if delay > 0 {
            self.stats.delayed += 1;
        }
        let due_ns = (t_ns + delay).max(self.last_due[slot]);
        self.last_due[slot] = due_ns;
        self.queue.push(Queued {
            due_ns,
            seq: self.seq,
            frame,
        });
        self.seq += 1;
    }

    /// Moves frames due by `now_ns` to `out` as `(due time, frame)`, in due order.
    pub fn release(&mut self, now_ns: u64, out: &mut Vec<(u64, Frame)>) {
        if self.queue.iter().all(|q| q.due_ns > now_ns) {
            return;
        }
        self.queue.sort_by_key(|q| (q.due_ns, q.seq));
        let n = self.queue.iter().take_while(|q| q.due_ns <= now_ns).count();
        out.extend(self.queue.drain(..n).map(|q| (q.due_ns, q.frame)));
    }

    /// Earliest due time of a queued frame.
    pub fn next_due_ns(&self) -> Option<u64> {
        self.queue.iter().map(|q| q.due_ns).min()
    }

    /// Drops every queued frame (end of run), counting them.
    pub fn discard_queue(&mut self) {
        self.stats.delayed_discarded += self.queue.len() as u64;
        self.queue.clear();
    }

    /// Next foreign-sender frame time.
    pub fn next_foreign_ns(&self) -> Option<u64> {
        self.foreign
            .iter()
            .filter(|f| f.next_ns < f.end_ns)
            .map(|f| f.next_ns)
            .min()
    }

    /// The foreign frames due at `t_ns` (each sender advances to its next time).
    pub fn foreign_due(&mut self, t_ns: u64, out: &mut Vec<Foreign>) {
        for f in &mut self.foreign {
            if f.next_ns <= t_ns && f.next_ns < f.end_ns {
                while f.next_ns <= t_ns {
                    f.next_ns += f.period_ns;
                }
                self.stats.foreign += 1;
                out.push(f.clone());
            }
        }
    }

    /// Counts so far.
    pub fn stats(&self) -> FaultStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stop(start: f64, dur: f64, msg: &str) -> Fault {
        Fault::Stop {
            start_s: start,
            duration_s: dur,
            message: msg.into(),
        }
    }

    #[test]
    fn windows_are_half_open_and_targeted() {
        let mut f = Faults::new(&[stop(1.0, 0.5, "WHEEL_SPEEDS")], 1);
        assert!(!f.stopped(0, 999_999_999));
        assert!(f.stopped(0, 1_000_000_000));
        assert!(f.stopped(0, 1_499_999_999));
        assert!(!f.stopped(0, 1_500_000_000));
        assert!(!f.stopped(1, 1_200_000_000));
        assert_eq!(f.stats().stopped, 2);
    }

    #[test]
    fn jump_counter_skips_inside_the_window_and_runs_on_after_it() {
        let j = Fault::JumpCounter {
            start_s: 1.0,
            duration_s: 0.025,
            message: "WHEEL_SPEEDS".into(),
            step: 3,
        };
        let mut f = Faults::new(&[j], 1);
        let ms = 1_000_000;
        // Natural counters 0, 1, 2, ... every 10 ms from 0.99 s; the window covers 1.00-1.02 s.
        let sent: Vec<u8> = (0..6u8)
            .map(|k| f.counter(0, 990 * ms + u64::from(k) * 10 * ms, k, 16))
            .collect();
        assert_eq!(sent, vec![0, 3, 6, 9, 10, 11]);
        // Another message is untouched, and the offset wraps with the counter.
        assert_eq!(f.counter(1, 1000 * ms, 15, 16), 15);
        assert_eq!(f.counter(0, 2000 * ms, 15, 16), (15 + 6) % 16);
        assert_eq!(f.stats().jumped, 3);
    }

    #[test]
    fn raw_value_names_its_signal_inside_the_window_only() {
        let r = Fault::RawValue {
            start_s: 1.0,
            duration_s: 0.5,
            message: "VEHICLE_DYNAMICS".into(),
            signal: "VEHICLE_SPEED".into(),
            raw: 0xFFFF,
        };
        let f = Faults::new(&[r], 1);
        assert_eq!(
            f.raw_value(1, 1_000_000_000),
            Some(("VEHICLE_SPEED", 0xFFFF))
        );
        assert_eq!(f.raw_value(1, 1_500_000_000), None);
        assert_eq!(f.raw_value(0, 1_200_000_000), None);
    }

    #[test]
    fn delay_keeps_order_within_a_message() {
        let d = Fault::Delay {
            start_s: 0.0,
            duration_s: 0.015,
            message: "all".into(),
            delay_ms: 20.0,
        };
        let mut f = Faults::new(&[d], 1);
        let fr = |b| Frame::standard(0x200, &[b]).unwrap();
        f.enqueue(0, 0, fr(0)); // due 20 ms
        f.enqueue(0, 10_000_000, fr(1)); // due 30 ms
        f.enqueue(0, 20_000_000, fr(2)); // window over: due 20 ms, kept behind: 30 ms
        let mut out = Vec::new();
        f.release(19_999_999, &mut out);
        assert!(out.is_empty());
        f.release(20_000_000, &mut out);
        assert_eq!(out, vec![(20_000_000, fr(0))]);
        f.release(30_000_000, &mut out);
        assert_eq!(out.len(), 3);
        assert_eq!(out[2], (30_000_000, fr(2)));
        assert_eq!(f.stats().delayed, 2);
    }
}
