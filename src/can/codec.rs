//! A message compiled from the DBC for the control loop: encode and decode with no allocation.
//!
//! Build a [`MessageCodec`] once at start-up (from [`crate::can::Dbc`]), look up the signal
//! indices you need with [`MessageCodec::signal_index`], then at run time call
//! [`MessageCodec::encode`] and [`MessageCodec::decode`] with `f64` slices indexed by signal.
//! The alive counter and the CRC (see [`crate::can::crc`]) are filled and checked by the codec.

use super::crc::frame_crc;
use super::frame::{Frame, FrameError, FrameKind};
use super::signal::{MuxRole, RawError, SignalCodec, SignalRole, PADDED};

/// A message of the DBC, ready to encode and decode.
#[derive(Clone, Debug)]
pub struct MessageCodec {
    pub(crate) name: String,
    pub(crate) id: u32,
    pub(crate) extended: bool,
    pub(crate) dlc: u8,
    pub(crate) cycle_time_ms: Option<u32>,
    pub(crate) data_id: Option<u16>,
    pub(crate) transmitter: Option<String>,
    pub(crate) comment: Option<String>,
    pub(crate) signals: Vec<SignalCodec>,
    pub(crate) counter: Option<usize>,
    pub(crate) crc: Option<usize>,
    pub(crate) crc_byte: usize,
    pub(crate) multiplexor: Option<usize>,
}

/// What a successful unpack learnt besides the signal values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecodeInfo {
    /// The alive counter's value, when the message has one.
    pub counter: Option<u8>,
    /// When the message has a CRC that does not match (only [`MessageCodec::unpack`] returns
    /// this; [`MessageCodec::decode`] turns it into [`DecodeError::Crc`]).
    pub crc_mismatch: Option<CrcMismatch>,
    /// Index of the first signal whose decoded value lies outside its DBC range, or is not a
    /// number at all (NaN or an infinity from a float signal, with or without a range).
    pub out_of_range: Option<usize>,
    /// The multiplexer switch's raw value, for multiplexed messages.
    pub multiplexor: Option<u64>,
}

/// A CRC that did not match.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CrcMismatch {
    /// The CRC computed over the received data.
    pub expected: u8,
    /// The CRC byte the frame carried.
    pub got: u8,
}

/// Why a frame could not be decoded as this message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The frame's identifier (or its standard/extended format) is not this message's.
    #[error("frame id {got:#x} is not message id {expected:#x}")]
    WrongId {
        /// This message's identifier.
        expected: u32,
        /// The frame's identifier.
        got: u32,
    },
    /// A remote (RTR) frame carries no data.
    #[error("remote frame carries no data")]
    Remote,
    /// The payload length differs from the DBC's.
    #[error("payload is {got} bytes, the DBC says {expected}")]
    WrongDlc {
        /// Length from the DBC.
        expected: usize,
        /// Length received.
        got: usize,
    },
    /// The CRC byte does not match the data.
    #[error("CRC mismatch: computed {expected:#04x}, frame carries {got:#04x}")]
    Crc {
        /// The CRC computed over the received data.
        expected: u8,
        /// The CRC byte the frame carried.
        got: u8,
    },
    /// The output slice does not have one slot per signal.
    #[error("output has {got} slots, the message has {expected} signals")]
    OutputLength {
        /// Number of signals.
        expected: usize,
        /// Slots given.
        got: usize,
    },
    /// No message of the DBC has this identifier.
    #[error("no message with id {id:#x} in the DBC")]
    UnknownId {
        /// The frame's identifier.
        id: u32,
    },
}

/// Why values could not be encoded.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// The value slice does not have one value per signal.
    #[error("message {message}: {got} values given, the message has {expected} signals")]
    ValueCount {
        /// The message.
        message: String,
        /// Number of signals.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// The value lies outside the signal's DBC `[min|max]`.
    #[error("signal {signal}: value {value} is outside the DBC range [{min}, {max}]")]
    OutOfRange {
        /// The signal.
        signal: String,
        /// The value given.
        value: f64,
        /// DBC minimum.
        min: f64,
        /// DBC maximum.
        max: f64,
    },
    /// The value is inside the DBC range but the raw field cannot hold it.
    #[error("signal {signal}: value {value} does not fit the raw field ([{lo}, {hi}])")]
    NotRepresentable {
        /// The signal.
        signal: String,
        /// The value given.
        value: f64,
        /// Smallest value the field carries.
        lo: f64,
        /// Largest value the field carries.
        hi: f64,
    },
    /// NaN or infinite.
    #[error("signal {signal}: value {value} is not a finite number")]
    NotFinite {
        /// The signal.
        signal: String,
        /// The value given.
        value: f64,
    },
    /// The counter value does not fit the counter signal.
    #[error("message {message}: counter {counter} exceeds the counter's maximum {max}")]
    CounterRange {
        /// The message.
        message: String,
        /// The counter given.
        counter: u8,
        /// Largest counter value.
        max: u8,
    },
    /// By-name encoding named a signal the message does not have.
    #[error("message {message} has no signal {signal}")]
    UnknownSignal {
        /// The message.
        message: String,
        /// The name given.
        signal: String,
    },
    /// By-name encoding left out a signal the frame needs.
    #[error("message {message}: no value given for signal {signal}")]
    MissingSignal {
        /// The message.
        message: String,
        /// The signal.
        signal: String,
    },
    /// By-name encoding named a message the DBC does not have.
    #[error("no message {message} in the DBC")]
    UnknownMessage {
        /// The name given.
        message: String,
    },
    /// The frame could not be built (the DBC validated this at load, so this is a bug).
    #[error("building the frame: {0}")]
    Frame(#[from] FrameError),
}

impl MessageCodec {
    /// Message name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// CAN identifier (11 or 29 bits, without flags).
    pub fn id(&self) -> u32 {
        self.id
    }
    /// True for a 29-bit identifier.
    pub fn is_extended(&self) -> bool {
        self.extended
    }
    /// Payload length in bytes from the DBC.
    pub fn dlc(&self) -> usize {
        usize::from(self.dlc)
    }
    /// `GenMsgCycleTime` in milliseconds (`None` when absent or 0).
    pub fn cycle_time_ms(&self) -> Option<u32> {
        self.cycle_time_ms
    }
    /// The `DataID` message attribute (or its default) used in the CRC; `None` when the DBC
    /// defines neither, in which case the CRC is computed with data ID 0.
    pub fn data_id(&self) -> Option<u16> {
        self.data_id
    }
    /// Sending node.
    pub fn transmitter(&self) -> Option<&str> {
        self.transmitter.as_deref()
    }
    /// The message's `CM_` comment.
    pub fn comment(&self) -> Option<&str> {
        self.comment.as_deref()
    }
    /// The signals, in DBC order; slices passed to encode/decode use these indices.
    pub fn signals(&self) -> &[SignalCodec] {
        &self.signals
    }
    /// Index of a signal by name.
    pub fn signal_index(&self, name: &str) -> Option<usize> {
        self.signals.iter().position(|s| s.name == name)
    }
    /// Index of the alive counter signal.
    pub fn counter_index(&self) -> Option<usize> {
        self.counter
    }
    /// Index of the CRC signal.
    pub fn crc_index(&self) -> Option<usize> {
        self.crc
    }
    /// Index of the multiplexer switch.
    pub fn multiplexor_index(&self) -> Option<usize> {
        self.multiplexor
    }
    /// Number of distinct counter values (16 for a 4-bit counter); `None` without a counter.
    pub fn counter_modulus(&self) -> Option<u16> {
        self.counter.map(|i| 1u16 << self.signals[i].size)
    }
    /// The counter value that follows `counter` (wrapping 15 -> 0 for a 4-bit counter).
    pub fn next_counter(&self, counter: u8) -> u8 {
        match self.counter_modulus() {
            Some(m) => ((u16::from(counter) + 1) % m) as u8,
            None => 0,
        }
    }

    /// Encodes one frame. `values` has one entry per signal (see [`Self::signals`]); the
    /// entries of the counter and CRC signals, and of multiplexed signals the switch value
    /// does not select, are ignored (NaN is fine there). `counter` is written to the counter
    /// signal and the CRC computed last. A value outside its DBC range, or one the raw field
    /// cannot hold, is refused with an error naming the signal: nothing is clamped or wrapped.
    pub fn encode(&self, values: &[f64], counter: u8) -> Result<Frame, EncodeError> {
        if values.len() != self.signals.len() {
            return Err(EncodeError::ValueCount {
                message: self.name.clone(),
                expected: self.signals.len(),
                got: values.len(),
            });
        }
        let mut buf = [0u8; PADDED];
        let mux_value = match self.multiplexor {
            Some(m) => {
                let raw = self.raw_for(m, values[m])?;
                self.signals[m].insert_padded(&mut buf, raw);
                Some(raw)
            }
            None => None,
        };
        for (i, s) in self.signals.iter().enumerate() {
            if s.role != SignalRole::Data || Some(i) == self.multiplexor {
                continue;
            }
            if let MuxRole::Multiplexed(k) = s.mux {
                if mux_value != Some(k) {
                    continue;
                }
            }
            let raw = self.raw_for(i, values[i])?;
            s.insert_padded(&mut buf, raw);
        }
        if let Some(c) = self.counter {
            let max = ((1u16 << self.signals[c].size) - 1) as u8;
            if counter > max {
                return Err(EncodeError::CounterRange {
                    message: self.name.clone(),
                    counter,
                    max,
                });
            }
            self.signals[c].insert_padded(&mut buf, u64::from(counter));
        }
        if let Some(c) = self.crc {
            let crc = frame_crc(
                self.data_id.unwrap_or(0),
                &buf[..usize::from(self.dlc)],
                self.crc_byte,
            );
            self.signals[c].insert_padded(&mut buf, u64::from(crc));
        }
        let data = &buf[..usize::from(self.dlc)];
        let frame = if self.dlc > 8 {
            Frame::fd(self.id, self.extended, data, true, false)?
        } else {
            Frame::new(self.id, self.extended, data)?
        };
        Ok(frame)
    }

    fn raw_for(&self, i: usize, value: f64) -> Result<u64, EncodeError> {
        let s = &self.signals[i];
        s.to_raw(value).map_err(|e| match e {
            RawError::NotFinite => EncodeError::NotFinite {
                signal: s.name.clone(),
                value,
            },
            RawError::OutOfRange => {
                let (min, max) = s.range.unwrap_or((f64::NAN, f64::NAN));
                EncodeError::OutOfRange {
                    signal: s.name.clone(),
                    value,
                    min,
                    max,
                }
            }
            RawError::NotRepresentable => {
                let (lo, hi) = s.raw_span();
                EncodeError::NotRepresentable {
                    signal: s.name.clone(),
                    value,
                    lo,
                    hi,
                }
            }
        })
    }

    fn check_frame(&self, frame: &Frame, out_len: usize) -> Result<(), DecodeError> {
        if frame.id() != self.id || frame.is_extended() != self.extended {
            return Err(DecodeError::WrongId {
                expected: self.id,
                got: frame.id(),
            });
        }
        if frame.kind() == FrameKind::Remote {
            return Err(DecodeError::Remote);
        }
        if frame.len() != usize::from(self.dlc) {
            return Err(DecodeError::WrongDlc {
                expected: usize::from(self.dlc),
                got: frame.len(),
            });
        }
        if out_len != self.signals.len() {
            return Err(DecodeError::OutputLength {
                expected: self.signals.len(),
                got: out_len,
            });
        }
        Ok(())
    }

    /// Decodes a frame for the control loop: identifier, length and CRC must all be right.
    /// On success `out[i]` holds signal `i`'s physical value (raw * factor + offset; raw
    /// values for counter and CRC), NaN for multiplexed signals the frame does not carry.
    /// On error `out` is left unspecified and must not be used.
    pub fn decode(&self, frame: &Frame, out: &mut [f64]) -> Result<DecodeInfo, DecodeError> {
        let info = self.unpack(frame, out)?;
        if let Some(m) = info.crc_mismatch {
            return Err(DecodeError::Crc {
                expected: m.expected,
                got: m.got,
            });
        }
        Ok(info)
    }

    /// Like [`Self::decode`] but a CRC mismatch is reported in [`DecodeInfo::crc_mismatch`]
    /// with the values still unpacked, for tools that show what a corrupted frame said.
    pub fn unpack(&self, frame: &Frame, out: &mut [f64]) -> Result<DecodeInfo, DecodeError> {
        self.check_frame(frame, out.len())?;
        let buf = frame.padded_data();
        let mux = self
            .multiplexor
            .map(|m| self.signals[m].extract_padded(buf));
        let mut out_of_range = None;
        for (i, (s, slot)) in self.signals.iter().zip(out.iter_mut()).enumerate() {
            if let MuxRole::Multiplexed(k) = s.mux {
                if mux != Some(k) {
                    *slot = f64::NAN;
                    continue;
                }
            }
            let v = s.physical(s.extract_padded(buf));
            // NaN and the infinities (float signals) are out of range too, declared range or
            // none: they are no reading.
            if out_of_range.is_none() && !(v.is_finite() && s.in_range(v)) {
                out_of_range = Some(i);
            }
            *slot = v;
        }
        let counter = self
            .counter
            .map(|c| self.signals[c].extract_padded(buf) as u8);
        let crc_mismatch = self.crc.and_then(|c| {
            let got = self.signals[c].extract_padded(buf) as u8;
            let expected = frame_crc(self.data_id.unwrap_or(0), frame.data(), self.crc_byte);
            (got != expected).then_some(CrcMismatch { expected, got })
        });
        Ok(DecodeInfo {
            counter,
            crc_mismatch,
            out_of_range,
            multiplexor: mux,
        })
    }

    /// Encodes from `(signal name, value)` pairs, for tools. Every data signal the frame
    /// carries must be named; counter and CRC are filled by the codec.
    pub fn encode_named(&self, values: &[(&str, f64)], counter: u8) -> Result<Frame, EncodeError> {
        let mut v = vec![f64::NAN; self.signals.len()];
        for &(name, value) in values {
            let i = self
                .signal_index(name)
                .ok_or_else(|| EncodeError::UnknownSignal {
                    message: self.name.clone(),
                    signal: name.to_string(),
                })?;
            v[i] = value;
        }
        let mux_raw = self
            .multiplexor
            .and_then(|m| self.signals[m].to_raw(v[m]).ok());
        for (i, s) in self.signals.iter().enumerate() {
            let carried = match s.mux {
                MuxRole::Multiplexed(k) => mux_raw == Some(k),
                _ => true,
            };
            if carried && s.role == SignalRole::Data && v[i].is_nan() {
                return Err(EncodeError::MissingSignal {
                    message: self.name.clone(),
                    signal: s.name.clone(),
                });
            }
        }
        self.encode(&v, counter)
    }

    /// Decodes to `(signal name, value)` pairs of the signals the frame carries, for tools.
    /// Checks identifier, length and CRC like [`Self::decode`].
    pub fn decode_named(&self, frame: &Frame) -> Result<Vec<(&str, f64)>, DecodeError> {
        let mut v = vec![0.0; self.signals.len()];
        let info = self.decode(frame, &mut v)?;
        Ok(self
            .signals
            .iter()
            .enumerate()
            .zip(v)
            .filter(|((i, _), _)| self.carries(*i, &info))
            .map(|((_, s), x)| (s.name.as_str(), x))
            .collect())
    }

    /// True when the frame described by `info` carries signal `index` (false only for
    /// multiplexed signals the switch did not select, and for indices out of range).
    pub fn carries(&self, index: usize, info: &DecodeInfo) -> bool {
        match self.signals.get(index).map(|s| s.mux) {
            Some(MuxRole::Multiplexed(k)) => info.multiplexor == Some(k),
            Some(_) => true,
            None => false,
        }
    }
}
