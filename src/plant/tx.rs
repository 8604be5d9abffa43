//! Encoding the emulator's outgoing messages: values saturated to the DBC ranges (as the
//! DBC asks of senders), counter and CRC filled by the codec.

use super::error::PlantError;
use crate::can::{Dbc, EncodeError, Frame, MessageCodec, SignalRole};

/// One outgoing message with its value slots and alive counter.
#[derive(Clone, Debug)]
pub struct OutMessage {
    codec: MessageCodec,
    values: Vec<f64>,
    counter: u8,
}

impl OutMessage {
    /// The DBC's message `name`, with the indices of `signals` (in the order given).
    pub fn new(dbc: &Dbc, name: &str, signals: &[&str]) -> Result<(Self, Vec<usize>), PlantError> {
        let codec = dbc
            .message(name)
            .ok_or_else(|| PlantError::Dbc(format!("no message {name}")))?
            .clone();
        let idx = signals
            .iter()
            .map(|s| {
                codec
                    .signal_index(s)
                    .ok_or_else(|| PlantError::Dbc(format!("message {name} has no signal {s}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut values = vec![0.0; codec.signals().len()];
        for (v, s) in values.iter_mut().zip(codec.signals()) {
            // Start every data signal at a value its range allows.
            if let Some((lo, hi)) = s.range() {
                *v = 0.0f64.clamp(lo.min(hi), hi.max(lo));
            }
        }
        Ok((
            OutMessage {
                codec,
                values,
                counter: 0,
            },
            idx,
        ))
    }

    /// The codec.
    pub fn codec(&self) -> &MessageCodec {
        &self.codec
    }

    /// Sets signal `i`, saturated to its DBC range. NaN is kept (the encoder refuses it).
    pub fn set(&mut self, i: usize, value: f64) {
        let s = &self.codec.signals()[i];
        self.values[i] = match s.range() {
            Some((lo, hi)) if !value.is_nan() => value.clamp(lo.min(hi), hi.max(lo)),
            _ => value,
        };
    }

    /// Takes the next alive counter value (each generated frame uses one, sent or not).
    pub fn take_counter(&mut self) -> u8 {
        let c = self.counter;
        self.counter = self.codec.next_counter(c);
        c
    }

    /// Encodes the current values with `counter`.
    pub fn encode(&self, counter: u8) -> Result<Frame, EncodeError> {
        self.codec.encode(&self.values, counter)
    }

    /// `frame` (this message, as [`Self::encode`] made it) with signal `i`'s raw field set to
    /// `raw` (two's complement for signed fields) and the CRC recomputed: a well-formed frame
    /// carrying a value the encoder would refuse.
    pub fn with_raw(&self, frame: Frame, i: usize, raw: i64) -> Frame {
        let c = &self.codec;
        let mut f = frame;
        c.signals[i].insert(f.data_mut(), raw as u64);
        if let Some(k) = c.crc {
            let crc = crate::can::crc::frame_crc(c.data_id.unwrap_or(0), f.data(), c.crc_byte);
            c.signals[k].insert(f.data_mut(), u64::from(crc));
        }
        f
    }

    /// Byte index of the CRC in the payload, when the message has one.
    pub fn crc_byte(&self) -> Option<usize> {
        let i = self.codec.crc_index()?;
        let s = &self.codec.signals()[i];
        debug_assert_eq!(s.role(), SignalRole::Crc);
        Some(usize::from(s.start_bit() / 8))
    }
}
