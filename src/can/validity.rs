//! Receive-side validity of one message stream: CRC, length, alive counter, range and
//! staleness, folded into a valid/invalid state with a leaky bucket (as panda/opendbc do).
//!
//! Pure: no I/O, no clock. Feed every decode outcome of the message with its receive time
//! ([`RxMonitor::observe`]) and tick it with the current time ([`RxMonitor::tick`]) every
//! control period. Nothing is allocated after construction.
//!
//! The rules, with the [`RxConfig`] parameters:
//!
//! - A frame is *good* when it decodes (right identifier, length and CRC), its values are
//!   inside their DBC ranges, and its alive counter is the previous good frame's + 1 (mod
//!   the counter's modulus). The first frame, and the first after a stale period, sets the
//!   counter reference and is good.
//! - A bad frame (CRC, length, range, repeated counter, skipped counter) adds `error_cost` to
//!   the bucket (capped at `bucket_cap`); a good frame drains 1.
//! - The stream trips to invalid when the bucket exceeds `trip_level`, and becomes valid again
//!   only when it has drained to `recover_level` or below. So isolated errors are tolerated,
//!   a burst trips, and recovery needs a run of good frames.
//! - Stale: no good frame for more than `stale_cycles` cycle times. Stale is invalid; leaving
//!   it sets the bucket above `trip_level`, so a stream that went quiet must prove itself
//!   again. Each entry into stale counts one `stale_events`.
//! - A frozen counter (the same value again and again) is a stream of repeats, each one an
//!   error, so it trips after `trip_level / error_cost + 1` frames.
//! - Before the first good frame the stream is invalid.
//! - Time never runs backwards: the last-good-frame time only ever advances, so a frame
//!   stamped earlier than the previous good one (a clock step) cannot make the stream stale.
//!
//! Defaults (`RxConfig::new`): `stale_cycles` 3, `error_cost` 5, `trip_level` 10,
//! `recover_level` 0, `bucket_cap` 50. At 100 Hz: three consecutive bad frames trip it (30 ms),
//! stale after 30 ms of silence, and recovery needs 11..50 good frames (110..500 ms).

use super::codec::{DecodeError, DecodeInfo, MessageCodec};

/// Parameters of an [`RxMonitor`]; see the module documentation for what each does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RxConfig {
    /// Expected time between frames, ns.
    pub cycle_time_ns: u64,
    /// Stale after this many cycle times without a good frame.
    pub stale_cycles: u32,
    /// Number of distinct counter values (16 for a 4-bit counter); 0 when the message has
    /// no counter.
    pub counter_modulus: u16,
    /// Bucket increase per bad frame.
    pub error_cost: u32,
    /// Invalid when the bucket exceeds this.
    pub trip_level: u32,
    /// Valid again once a tripped bucket has drained to this.
    pub recover_level: u32,
    /// The bucket never exceeds this, which bounds recovery time.
    pub bucket_cap: u32,
}

impl RxConfig {
    /// Default parameters for a stream with this cycle time and counter modulus.
    pub fn new(cycle_time_ns: u64, counter_modulus: u16) -> Self {
        RxConfig {
            cycle_time_ns,
            stale_cycles: 3,
            counter_modulus,
            error_cost: 5,
            trip_level: 10,
            recover_level: 0,
            bucket_cap: 50,
        }
    }

    /// Defaults for a DBC message, from its `GenMsgCycleTime` and counter; `None` when the
    /// DBC gives no cycle time.
    pub fn for_message(codec: &MessageCodec) -> Option<Self> {
        let ms = codec.cycle_time_ms()?;
        Some(Self::new(
            u64::from(ms) * 1_000_000,
            codec.counter_modulus().unwrap_or(0),
        ))
    }
}

/// What one received frame was judged to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RxEvent {
    /// Good frame.
    Ok,
    /// CRC mismatch.
    Crc,
    /// Wrong payload length, or a remote frame.
    Dlc,
    /// A value outside its DBC range (the signal index).
    Range(usize),
    /// Same counter as the previous good frame.
    CounterRepeat,
    /// Counter advanced by more than one; `lost` frames were skipped.
    CounterJump {
        /// Frames missing between the previous good frame and this one.
        lost: u16,
    },
    /// Not this message's frame (wrong identifier or output size): ignored, not counted.
    Ignored,
}

impl RxEvent {
    /// Short name, as `imcctl decode` prints it: `ok`, `crc`, `dlc`, `range`,
    /// `counter-repeat`, `counter-jump`, `ignored`.
    pub fn as_str(&self) -> &'static str {
        match self {
            RxEvent::Ok => "ok",
            RxEvent::Crc => "crc",
            RxEvent::Dlc => "dlc",
            RxEvent::Range(_) => "range",
            RxEvent::CounterRepeat => "counter-repeat",
            RxEvent::CounterJump { .. } => "counter-jump",
            RxEvent::Ignored => "ignored",
        }
    }
}

/// Counts since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxStats {
    /// Good frames.
    pub frames_ok: u64,
    /// CRC mismatches.
    pub crc_errors: u64,
    /// Wrong lengths and remote frames.
    pub dlc_errors: u64,
    /// Frames with a value outside its DBC range.
    pub range_errors: u64,
    /// Counter repeats (frozen counter).
    pub counter_repeats: u64,
    /// Counter skips of more than one.
    pub counter_jumps: u64,
    /// Entries into the stale state.
    pub stale_events: u64,
}

/// Validity state of one received message stream.
#[derive(Clone, Debug)]
pub struct RxMonitor {
    cfg: RxConfig,
    stats: RxStats,
    bucket: u32,
    tripped: bool,
    stale: bool,
    last_counter: Option<u16>,
    /// Last good frame, or the first time seen (observe or tick) before any.
    reference_ns: Option<u64>,
    seen_good: bool,
}

impl RxMonitor {
    /// A monitor with nothing received yet (invalid).
    pub fn new(cfg: RxConfig) -> Self {
        RxMonitor {
            cfg,
            stats: RxStats::default(),
            bucket: 0,
            tripped: false,
            stale: false,
            last_counter: None,
            reference_ns: None,
            seen_good: false,
        }
    }

    /// The parameters.
    pub fn config(&self) -> &RxConfig {
        &self.cfg
    }

    /// Judges one decode outcome of this message received at `t_ns`.
    pub fn observe(&mut self, t_ns: u64, outcome: &Result<DecodeInfo, DecodeError>) -> RxEvent {
        self.tick(t_ns);
        let event = match outcome {
            Err(DecodeError::Crc { .. }) => RxEvent::Crc,
            Err(DecodeError::WrongDlc { .. }) | Err(DecodeError::Remote) => RxEvent::Dlc,
            Err(_) => return RxEvent::Ignored,
            Ok(info) if info.crc_mismatch.is_some() => RxEvent::Crc,
            Ok(info) => match info.out_of_range {
                Some(i) => RxEvent::Range(i),
                None => self.judge_counter(info.counter),
            },
        };
        match event {
            RxEvent::Ok => {
                self.stats.frames_ok += 1;
                self.bucket = self.bucket.saturating_sub(1);
                self.seen_good = true;
                self.stale = false;
                // Never backwards: a frame whose time was back-dated (a wall-clock step while
                // it was in flight) must not make the stream look older than it is.
                self.reference_ns = Some(self.reference_ns.map_or(t_ns, |r| r.max(t_ns)));
            }
            _ => {
                match event {
                    RxEvent::Crc => self.stats.crc_errors += 1,
                    RxEvent::Dlc => self.stats.dlc_errors += 1,
                    RxEvent::Range(_) => self.stats.range_errors += 1,
                    RxEvent::CounterRepeat => self.stats.counter_repeats += 1,
                    RxEvent::CounterJump { .. } => self.stats.counter_jumps += 1,
                    RxEvent::Ok | RxEvent::Ignored => {}
                }
                self.bucket = (self.bucket + self.cfg.error_cost).min(self.cfg.bucket_cap);
            }
        }
        self.update_trip();
        event
    }

    fn judge_counter(&mut self, counter: Option<u8>) -> RxEvent {
        let (Some(c), m) = (counter, self.cfg.counter_modulus) else {
            return RxEvent::Ok;
        };
        if m == 0 {
            return RxEvent::Ok;
        }
        let c = u16::from(c) % m;
        let event = match self.last_counter {
            None => RxEvent::Ok,
            Some(last) => match (c + m - last) % m {
                0 => RxEvent::CounterRepeat,
                1 => RxEvent::Ok,
                d => RxEvent::CounterJump { lost: d - 1 },
            },
        };
        // A jump resynchronises on the new value; a repeat leaves the reference where it is.
        if event != RxEvent::CounterRepeat {
            self.last_counter = Some(c);
        }
        event
    }

    fn update_trip(&mut self) {
        if self.bucket > self.cfg.trip_level {
            self.tripped = true;
        } else if self.bucket <= self.cfg.recover_level {
            self.tripped = false;
        }
    }

    /// Advances time to `now_ns` (staleness); returns [`Self::is_valid`].
    pub fn tick(&mut self, now_ns: u64) -> bool {
        let reference = *self.reference_ns.get_or_insert(now_ns);
        let limit = self
            .cfg
            .cycle_time_ns
            .saturating_mul(u64::from(self.cfg.stale_cycles));
        if !self.stale && now_ns.saturating_sub(reference) > limit {
            self.stale = true;
            self.stats.stale_events += 1;
            self.last_counter = None;
            self.bucket = self.bucket.max(self.cfg.trip_level.saturating_add(1));
            self.update_trip();
        }
        self.is_valid()
    }

    /// True when the stream may be used: a good frame has been seen, it is not stale and the
    /// bucket has not tripped.
    pub fn is_valid(&self) -> bool {
        self.seen_good && !self.stale && !self.tripped
    }

    /// True while no good frame arrived within `stale_cycles` cycle times.
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// Current bucket level.
    pub fn bucket(&self) -> u32 {
        self.bucket
    }

    /// Counts since construction.
    pub fn stats(&self) -> &RxStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn ok(counter: u8) -> Result<DecodeInfo, DecodeError> {
        Ok(DecodeInfo {
            counter: Some(counter),
            crc_mismatch: None,
            out_of_range: None,
            multiplexor: None,
        })
    }

    fn mon() -> RxMonitor {
        RxMonitor::new(RxConfig::new(10 * MS, 16))
    }

    #[test]
    fn good_stream_is_valid_and_wraps() {
        let mut m = mon();
        assert!(!m.is_valid(), "invalid before the first frame");
        for i in 0..40u64 {
            assert_eq!(m.observe(i * 10 * MS, &ok((i % 16) as u8)), RxEvent::Ok);
            assert!(m.is_valid());
        }
        assert_eq!(m.stats().frames_ok, 40);
        assert_eq!(m.stats().counter_jumps + m.stats().counter_repeats, 0);
    }

    #[test]
    fn isolated_error_tolerated_burst_trips_recovery_needs_good_run() {
        let mut m = mon();
        let mut t = 0;
        let mut c = 0u8;
        let good = |m: &mut RxMonitor, t: &mut u64, c: &mut u8| {
            let e = m.observe(*t, &ok(*c));
            *t += 10 * MS;
            *c = (*c + 1) % 16;
            e
        };
        good(&mut m, &mut t, &mut c);
        let crc = Err(DecodeError::Crc {
            expected: 1,
            got: 2,
        });
        assert_eq!(m.observe(t, &crc), RxEvent::Crc);
        assert!(m.is_valid(), "one error (bucket 5) is tolerated");
        good(&mut m, &mut t, &mut c);
        m.observe(t, &crc);
        m.observe(t, &crc);
        // bucket: 5 -> 4 -> 9 -> 14 > 10
        assert!(!m.is_valid());
        assert_eq!(m.stats().crc_errors, 3);
        // Needs to drain to 0: 14 good frames.
        for i in 0..13 {
            good(&mut m, &mut t, &mut c);
            assert!(!m.is_valid(), "still invalid after {} good frames", i + 1);
        }
        good(&mut m, &mut t, &mut c);
        assert!(m.is_valid());
    }

    #[test]
    fn frozen_counter_trips() {
        let mut m = mon();
        m.observe(0, &ok(7));
        for i in 1..=3u64 {
            assert_eq!(m.observe(i * 10 * MS, &ok(7)), RxEvent::CounterRepeat);
        }
        assert!(!m.is_valid());
        assert_eq!(m.stats().counter_repeats, 3);
    }

    #[test]
    fn counter_jump_counts_lost_frames() {
        let mut m = mon();
        m.observe(0, &ok(14));
        assert_eq!(m.observe(10 * MS, &ok(2)), RxEvent::CounterJump { lost: 3 });
        assert_eq!(m.observe(20 * MS, &ok(3)), RxEvent::Ok);
        assert_eq!(m.stats().counter_jumps, 1);
    }

    #[test]
    fn stale_after_k_cycles_and_back() {
        let mut m = mon();
        m.observe(0, &ok(0));
        assert!(m.tick(30 * MS), "exactly 3 cycles is not yet stale");
        assert!(!m.tick(30 * MS + 1));
        assert!(m.is_stale());
        assert!(!m.tick(100 * MS));
        assert_eq!(m.stats().stale_events, 1, "one event per stale period");
        // Resumes with any counter value: no jump counted.
        assert_eq!(m.observe(200 * MS, &ok(9)), RxEvent::Ok);
        assert!(!m.is_stale());
        assert!(!m.is_valid(), "must prove itself again after stale");
        for i in 1..=11u64 {
            m.observe(200 * MS + i * 10 * MS, &ok(((9 + i) % 16) as u8));
        }
        assert!(m.is_valid());
    }

    #[test]
    fn a_back_dated_frame_never_moves_the_reference_backwards() {
        let mut m = mon();
        for i in 0..=10u64 {
            m.observe(i * 10 * MS, &ok(i as u8));
        }
        assert!(m.tick(105 * MS));
        // The next frame arrives on time but carries a time 30 ms before the previous good
        // frame's (a wall-clock step while it was in flight): still one good frame.
        assert_eq!(m.observe(70 * MS, &ok(11)), RxEvent::Ok);
        assert!(
            m.tick(105 * MS),
            "the last good frame is still the one at 100 ms, 5 ms ago: not stale"
        );
        assert!(
            m.tick(130 * MS) && !m.tick(130 * MS + 1),
            "stale 30 ms after 100 ms"
        );
    }

    #[test]
    fn never_received_goes_stale() {
        let mut m = mon();
        m.tick(0);
        m.tick(31 * MS);
        assert!(m.is_stale());
        assert_eq!(m.stats().stale_events, 1);
    }

    #[test]
    fn dlc_and_range_count_as_errors() {
        let mut m = mon();
        m.observe(0, &ok(0));
        let e = m.observe(
            10 * MS,
            &Err(DecodeError::WrongDlc {
                expected: 8,
                got: 7,
            }),
        );
        assert_eq!(e, RxEvent::Dlc);
        let r = Ok(DecodeInfo {
            counter: Some(1),
            crc_mismatch: None,
            out_of_range: Some(3),
            multiplexor: None,
        });
        assert_eq!(m.observe(20 * MS, &r), RxEvent::Range(3));
        assert_eq!(m.stats().dlc_errors, 1);
        assert_eq!(m.stats().range_errors, 1);
        assert_eq!(m.bucket(), 10);
        let wrong = Err(DecodeError::WrongId {
            expected: 1,
            got: 2,
        });
        assert_eq!(m.observe(30 * MS, &wrong), RxEvent::Ignored);
        assert_eq!(m.bucket(), 10);
    }

    #[test]
    fn trips_only_when_the_bucket_exceeds_the_trip_level() {
        // Two bad frames fill the bucket to exactly trip_level (10): still valid; a third trips.
        let mut m = mon();
        m.observe(0, &ok(0));
        let crc = Err(DecodeError::Crc {
            expected: 1,
            got: 2,
        });
        m.observe(10 * MS, &crc);
        m.observe(20 * MS, &crc);
        assert_eq!(m.bucket(), 10);
        assert!(
            m.is_valid(),
            "a bucket at the trip level has not exceeded it"
        );
        m.observe(30 * MS, &crc);
        assert!(!m.is_valid());
    }

    #[test]
    fn an_unpacked_crc_mismatch_is_a_crc_error() {
        // Tools feed unpack()'s outcome, where a bad CRC is a field rather than an error.
        let mut m = mon();
        m.observe(0, &ok(0));
        let bad = Ok(DecodeInfo {
            counter: Some(1),
            crc_mismatch: Some(crate::can::CrcMismatch {
                expected: 0x12,
                got: 0x34,
            }),
            out_of_range: None,
            multiplexor: None,
        });
        assert_eq!(m.observe(10 * MS, &bad), RxEvent::Crc);
        assert_eq!(m.stats().crc_errors, 1);
        assert_eq!(m.stats().frames_ok, 1);
    }

    #[test]
    fn event_names_as_imcctl_prints_them() {
        let names: Vec<&str> = [
            RxEvent::Ok,
            RxEvent::Crc,
            RxEvent::Dlc,
            RxEvent::Range(2),
            RxEvent::CounterRepeat,
            RxEvent::CounterJump { lost: 1 },
            RxEvent::Ignored,
        ]
        .iter()
        .map(RxEvent::as_str)
        .collect();
        assert_eq!(
            names,
            [
                "ok",
                "crc",
                "dlc",
                "range",
                "counter-repeat",
                "counter-jump",
                "ignored"
            ]
        );
    }

    #[test]
    fn config_from_the_dbc_cycle_time_and_counter() {
        let dbc = crate::can::Dbc::parse(include_str!("../../dbc/imcd.dbc")).expect("dbc");
        // ACTUATOR_CMD: GenMsgCycleTime 10 ms, a 4-bit COUNTER.
        let codec = dbc.message("ACTUATOR_CMD").expect("ACTUATOR_CMD");
        let cfg = RxConfig::for_message(codec).expect("a cycle time");
        assert_eq!(cfg, RxConfig::new(10 * MS, 16));
        assert_eq!(RxMonitor::new(cfg).config(), &cfg);
    }
}
