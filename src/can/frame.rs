//! One CAN frame as it travels on the bus, and a received frame with its kernel timestamp.
//!
//! `Frame` is `Copy` and fixed-size (64 data bytes) so the control loop can pass frames
//! around without allocating.

/// What kind of frame this is on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// Classic CAN data frame, 0..=8 bytes.
    Data,
    /// Classic CAN remote (RTR) frame; `len` is the requested DLC, no data bytes.
    Remote,
    /// CAN FD frame, 0..=64 bytes (lengths 0-8, 12, 16, 20, 24, 32, 48, 64).
    Fd {
        /// Bit-rate switch flag.
        brs: bool,
        /// Error-state-indicator flag.
        esi: bool,
    },
}

/// A CAN or CAN FD frame: identifier, kind and payload.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    id: u32,
    extended: bool,
    kind: FrameKind,
    len: u8,
    data: [u8; 64],
}

/// Why a frame could not be built.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FrameError {
    /// The identifier does not fit 11 bits (standard) or 29 bits (extended).
    #[error("CAN id {id:#x} does not fit a {bits}-bit identifier")]
    IdRange {
        /// The identifier given.
        id: u32,
        /// 11 or 29.
        bits: u8,
    },
    /// The payload is longer than the frame kind allows, or not a valid FD length.
    #[error("payload length {len} is not valid for a {kind} frame")]
    Length {
        /// The length given.
        len: usize,
        /// "classic" or "FD".
        kind: &'static str,
    },
}

/// Valid CAN FD payload lengths.
pub const FD_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

impl Frame {
    /// A classic data frame. `extended` selects a 29-bit identifier.
    pub fn new(id: u32, extended: bool, data: &[u8]) -> Result<Self, FrameError> {
        Self::build(id, extended, FrameKind::Data, data)
    }

    /// A classic data frame with an 11-bit identifier.
    pub fn standard(id: u32, data: &[u8]) -> Result<Self, FrameError> {
        Self::new(id, false, data)
    }

    /// A remote (RTR) frame requesting `dlc` bytes.
    pub fn remote(id: u32, extended: bool, dlc: u8) -> Result<Self, FrameError> {
        check_id(id, extended)?;
        if dlc > 8 {
            return Err(FrameError::Length {
                len: dlc as usize,
                kind: "classic",
            });
        }
        Ok(Frame {
            id,
            extended,
            kind: FrameKind::Remote,
            len: dlc,
            data: [0; 64],
        })
    }

    /// A CAN FD frame.
    pub fn fd(
        id: u32,
        extended: bool,
        data: &[u8],
        brs: bool,
        esi: bool,
    ) -> Result<Self, FrameError> {
        Self::build(id, extended, FrameKind::Fd { brs, esi }, data)
    }

    fn build(id: u32, extended: bool, kind: FrameKind, data: &[u8]) -> Result<Self, FrameError> {
        check_id(id, extended)?;
        let ok = match kind {
            FrameKind::Fd { .. } => FD_LENGTHS.contains(&data.len()),
            _ => data.len() <= 8,
        };
        if !ok {
            return Err(FrameError::Length {
                len: data.len(),
                kind: if matches!(kind, FrameKind::Fd { .. }) {
                    "FD"
                } else {
                    "classic"
                },
            });
        }
        let mut buf = [0u8; 64];
        buf[..data.len()].copy_from_slice(data);
        Ok(Frame {
            id,
            extended,
            kind,
            len: data.len() as u8,
            data: buf,
        })
    }

    /// The identifier (11 or 29 bits).
    pub fn id(&self) -> u32 {
        self.id
    }
    /// True for a 29-bit identifier.
    pub fn is_extended(&self) -> bool {
        self.extended
    }
    /// The frame kind.
    pub fn kind(&self) -> FrameKind {
        self.kind
    }
    /// Payload length in bytes (for a remote frame, the requested DLC).
    pub fn len(&self) -> usize {
        self.len as usize
    }
    /// True when the payload is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The payload (empty for a remote frame).
    pub fn data(&self) -> &[u8] {
        match self.kind {
            FrameKind::Remote => &[],
            _ => &self.data[..self.len as usize],
        }
    }
    /// The whole 64-byte payload buffer, past the frame's length too (what lies there is not
    /// the frame's: readers mask it off), for the codec's word reads.
    pub(crate) fn padded_data(&self) -> &[u8; 64] {
        &self.data
    }

    /// Mutable payload, for codecs that fill a frame in place.
    pub fn data_mut(&mut self) -> &mut [u8] {
        match self.kind {
            FrameKind::Remote => &mut [],
            _ => &mut self.data[..self.len as usize],
        }
    }
}

fn check_id(id: u32, extended: bool) -> Result<(), FrameError> {
    let bits = if extended { 29 } else { 11 };
    if id >> bits != 0 {
        return Err(FrameError::IdRange { id, bits });
    }
    Ok(())
}

impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Frame({:03X}", self.id)?;
        match self.kind {
            FrameKind::Remote => write!(f, " R{})", self.len),
            _ => {
                write!(f, " [")?;
                for b in self.data() {
                    write!(f, "{b:02X}")?;
                }
                write!(f, "])")
            }
        }
    }
}

/// A frame as received, with the kernel's receive timestamp.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Received {
    /// The frame.
    pub frame: Frame,
    /// Receive time, nanoseconds since the Unix epoch (CLOCK_REALTIME, from the kernel's
    /// SO_TIMESTAMP(ING) on SocketCAN, from the log line for candump files, from the
    /// sender's clock on the in-memory bus).
    pub t_ns: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_and_lengths_are_checked() {
        assert!(Frame::standard(0x7FF, &[0; 8]).is_ok());
        assert_eq!(
            Frame::standard(0x800, &[]),
            Err(FrameError::IdRange {
                id: 0x800,
                bits: 11
            })
        );
        assert!(Frame::new(0x1FFF_FFFF, true, &[]).is_ok());
        assert!(Frame::standard(1, &[0; 9]).is_err());
        assert!(Frame::fd(1, false, &[0; 12], true, false).is_ok());
        assert!(Frame::fd(1, false, &[0; 13], true, false).is_err());
        assert!(Frame::remote(1, false, 9).is_err());
        assert_eq!(Frame::remote(1, false, 4).unwrap().data(), &[] as &[u8]);
    }
}
