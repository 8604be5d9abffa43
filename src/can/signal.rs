//! One signal of a message, compiled for allocation-free packing and unpacking.
//!
//! Bit numbering follows the DBC convention. Byte `k` bit `b` (b = 0 is the least significant
//! bit) has DBC bit number `8k + b`.
//!
//! - Little-endian (Intel, `@1`): the start bit is the signal's least significant bit, and the
//!   signal runs towards higher bit numbers, carrying into the next byte.
//! - Big-endian (Motorola, `@0`): the start bit is the signal's *most* significant bit. The
//!   signal runs towards lower bit numbers inside a byte and, after bit 0 of byte `k`,
//!   continues at bit 7 of byte `k + 1` (the "sawtooth"). So `7|16@0` is bytes 0 and 1 as a
//!   big-endian u16, and `3|8@0` is the low nibble of byte 0 (high half of the value) followed
//!   by the high nibble of byte 1.

/// Byte order of a signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ByteOrder {
    /// Intel, DBC `@1`.
    LittleEndian,
    /// Motorola, DBC `@0`.
    BigEndian,
}

/// How the raw bits are read as a number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueKind {
    /// Unsigned integer (`+`).
    Unsigned,
    /// Two's-complement signed integer (`-`).
    Signed,
    /// IEEE 754 single precision (`SIG_VALTYPE_ ... : 1`), 32 bits.
    Float32,
    /// IEEE 754 double precision (`SIG_VALTYPE_ ... : 2`), 64 bits.
    Float64,
}

/// A signal's place in simple multiplexing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MuxRole {
    /// Always present.
    Plain,
    /// The multiplexer switch (`M`).
    Multiplexor,
    /// Present only when the switch's raw value equals this (`m<k>`).
    Multiplexed(u64),
}

/// What a signal is for, as far as the codec is concerned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SignalRole {
    /// Application data.
    Data,
    /// The alive counter, filled by the encoder.
    Counter,
    /// The CRC byte, filled by the encoder.
    Crc,
}

/// A compiled signal: layout, scaling, range and metadata.
#[derive(Clone, Debug)]
pub struct SignalCodec {
    pub(crate) name: String,
    pub(crate) unit: String,
    pub(crate) start_bit: u16,
    pub(crate) size: u8,
    pub(crate) byte_order: ByteOrder,
    pub(crate) kind: ValueKind,
    pub(crate) factor: f64,
    pub(crate) offset: f64,
    /// DBC `[min|max]`; `None` when the DBC gives `[0|0]` (no range declared).
    pub(crate) range: Option<(f64, f64)>,
    pub(crate) mux: MuxRole,
    pub(crate) role: SignalRole,
    pub(crate) value_table: Vec<(i64, String)>,
    pub(crate) comment: Option<String>,
    pub(crate) layout: Layout,
    pub(crate) decimals: Option<u8>,
}

/// Where the bits are: `n_bytes` bytes from `first_byte` assembled into one integer (little- or
/// big-endian as the signal), then shifted right by `shift` and masked to `size` bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    pub(crate) first_byte: u8,
    pub(crate) n_bytes: u8,
    pub(crate) shift: u8,
    /// The same bits read as the 8-byte word at `first_byte` of a 64-byte payload buffer: the
    /// right shift that brings the field to bit 0 of that word. `None` when the field spans
    /// more than 8 bytes or the word would run past byte 63 (then the byte loop reads it).
    /// One load, one shift and one mask per signal instead of a loop per byte: the control
    /// thread unpacks every consumed frame and packs ACTUATOR_CMD on each tick's latency path.
    pub(crate) word_shift: Option<u8>,
}

impl Layout {
    /// The layout of a signal, or `None` when it does not fit `frame_len` bytes.
    pub(crate) fn new(
        start_bit: u64,
        size: u64,
        order: ByteOrder,
        frame_len: usize,
    ) -> Option<Self> {
        if size == 0 || size > 64 {
            return None;
        }
        let (first, last, shift) = match order {
            ByteOrder::LittleEndian => {
                let last_bit = start_bit.checked_add(size - 1)?;
                (start_bit / 8, last_bit / 8, start_bit % 8)
            }
            ByteOrder::BigEndian => {
                // Position counted from the MSB of byte 0: linear = 8*byte + (7 - bit).
                let msb_linear = (start_bit / 8) * 8 + (7 - start_bit % 8);
                let lsb_linear = msb_linear.checked_add(size - 1)?;
                (start_bit / 8, lsb_linear / 8, 7 - lsb_linear % 8)
            }
        };
        if last >= frame_len as u64 {
            return None;
        }
        let n_bytes = last - first + 1;
        let word_shift = (n_bytes <= 8 && first + 8 <= PADDED as u64).then(|| match order {
            // The field's bytes are the word's low bytes.
            ByteOrder::LittleEndian => shift as u8,
            // The field's bytes are the word's high bytes.
            ByteOrder::BigEndian => (8 * (8 - n_bytes) + shift) as u8,
        });
        Some(Layout {
            first_byte: first as u8,
            n_bytes: n_bytes as u8,
            shift: shift as u8,
            word_shift,
        })
    }

    /// The DBC bit numbers the signal occupies, as a 512-bit mask (bit `n` of word `n / 64`).
    pub(crate) fn occupancy(&self, size: u8, order: ByteOrder) -> [u64; 8] {
        let mut mask = [0u64; 8];
        for i in 0..u32::from(size) {
            // Bit i of the raw value (i = 0 is the LSB) sits at this DBC bit number.
            let pos = match order {
                ByteOrder::LittleEndian => {
                    u32::from(self.first_byte) * 8 + u32::from(self.shift) + i
                }
                ByteOrder::BigEndian => {
                    let last = u32::from(self.first_byte) + u32::from(self.n_bytes) - 1;
                    let from_lsb_of_last = u32::from(self.shift) + i;
                    let byte = last - from_lsb_of_last / 8;
                    byte * 8 + from_lsb_of_last % 8
                }
            };
            mask[(pos / 64) as usize] |= 1 << (pos % 64);
        }
        mask
    }
}

/// The payload buffer the word reads and writes work on: a CAN FD frame's largest payload.
pub(crate) const PADDED: usize = 64;

#[inline]
fn mask(size: u8) -> u64 {
    if size >= 64 {
        u64::MAX
    } else {
        (1u64 << size) - 1
    }
}

impl SignalCodec {
    /// The signal's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The unit string from the DBC (may be empty).
    pub fn unit(&self) -> &str {
        &self.unit
    }
    /// DBC start bit (LSB for little-endian, MSB for big-endian signals).
    pub fn start_bit(&self) -> u16 {
        self.start_bit
    }
    /// Width in bits.
    pub fn size(&self) -> u8 {
        self.size
    }
    /// Byte order.
    pub fn byte_order(&self) -> ByteOrder {
        self.byte_order
    }
    /// Integer signedness or float type.
    pub fn kind(&self) -> ValueKind {
        self.kind
    }
    /// Scale: physical = raw * factor + offset.
    pub fn factor(&self) -> f64 {
        self.factor
    }
    /// Offset: physical = raw * factor + offset.
    pub fn offset(&self) -> f64 {
        self.offset
    }
    /// DBC physical range `[min, max]`, `None` when the DBC declares `[0|0]`.
    pub fn range(&self) -> Option<(f64, f64)> {
        self.range
    }
    /// Multiplexing role.
    pub fn mux(&self) -> MuxRole {
        self.mux
    }
    /// Counter, CRC or data.
    pub fn role(&self) -> SignalRole {
        self.role
    }
    /// `VAL_` entries (raw value, name).
    pub fn value_table(&self) -> &[(i64, String)] {
        &self.value_table
    }
    /// The name a `VAL_` table gives a raw value.
    pub fn value_name(&self, raw: i64) -> Option<&str> {
        self.value_table
            .iter()
            .find(|(v, _)| *v == raw)
            .map(|(_, n)| n.as_str())
    }
    /// The signal's `CM_` comment.
    pub fn comment(&self) -> Option<&str> {
        self.comment.as_deref()
    }
    /// Decimal places that show every value of this signal exactly (from factor and offset),
    /// `None` when no small number does (floats, factors like 1/3).
    pub fn decimals(&self) -> Option<u8> {
        self.decimals
    }

    /// The smallest and largest physical values the raw field can carry.
    pub fn raw_span(&self) -> (f64, f64) {
        let (lo, hi) = self.raw_limits();
        let a = lo * self.factor + self.offset;
        let b = hi * self.factor + self.offset;
        (a.min(b), a.max(b))
    }

    fn raw_limits(&self) -> (f64, f64) {
        match self.kind {
            ValueKind::Unsigned => (0.0, mask(self.size) as f64),
            ValueKind::Signed => {
                let half = (1u128 << (self.size - 1)) as f64;
                (-half, half - 1.0)
            }
            ValueKind::Float32 => (f32::MIN as f64, f32::MAX as f64),
            ValueKind::Float64 => (f64::MIN, f64::MAX),
        }
    }

    /// Reads the raw bits from a payload that the caller has checked is long enough.
    #[inline]
    pub(crate) fn extract(&self, data: &[u8]) -> u64 {
        let l = self.layout;
        let bytes = &data[l.first_byte as usize..(l.first_byte + l.n_bytes) as usize];
        let mut acc: u128 = 0;
        match self.byte_order {
            ByteOrder::LittleEndian => {
                for (i, &b) in bytes.iter().enumerate() {
                    acc |= u128::from(b) << (8 * i);
                }
            }
            ByteOrder::BigEndian => {
                for &b in bytes {
                    acc = (acc << 8) | u128::from(b);
                }
            }
        }
        ((acc >> l.shift) as u64) & mask(self.size)
    }

    /// Reads the raw bits from a whole 64-byte payload buffer (bytes past the frame's length
    /// are never part of the field: any value there is masked off). Same result as
    /// [`Self::extract`] on the frame's bytes.
    #[inline(always)]
    pub(crate) fn extract_padded(&self, buf: &[u8; PADDED]) -> u64 {
        let l = self.layout;
        match l.word_shift {
            Some(sh) => (self.read_word(buf, usize::from(l.first_byte)) >> sh) & mask(self.size),
            None => self.extract(buf),
        }
    }

    /// Writes raw bits into a whole 64-byte payload buffer, leaving every other bit as it was.
    /// Same result as [`Self::insert`] on the frame's bytes.
    #[inline(always)]
    pub(crate) fn insert_padded(&self, buf: &mut [u8; PADDED], raw: u64) {
        let l = self.layout;
        match l.word_shift {
            Some(sh) => {
                let at = usize::from(l.first_byte);
                let field = mask(self.size) << sh;
                let value = (raw & mask(self.size)) << sh;
                let word = (self.read_word(buf, at) & !field) | value;
                let bytes = match self.byte_order {
                    ByteOrder::LittleEndian => word.to_le_bytes(),
                    ByteOrder::BigEndian => word.to_be_bytes(),
                };
                buf[at..at + 8].copy_from_slice(&bytes);
            }
            None => self.insert(buf, raw),
        }
    }

    /// The 8 bytes from `at` as one integer in the signal's byte order (`at + 8 <= 64`, as
    /// [`Layout::word_shift`] ensures).
    #[inline(always)]
    fn read_word(&self, buf: &[u8; PADDED], at: usize) -> u64 {
        let mut w = [0u8; 8];
        w.copy_from_slice(&buf[at..at + 8]);
        match self.byte_order {
            ByteOrder::LittleEndian => u64::from_le_bytes(w),
            ByteOrder::BigEndian => u64::from_be_bytes(w),
        }
    }

    /// Writes raw bits (already masked to `size`) into a payload long enough for them.
    #[inline]
    pub(crate) fn insert(&self, data: &mut [u8], raw: u64) {
        let l = self.layout;
        let bytes = &mut data[l.first_byte as usize..(l.first_byte + l.n_bytes) as usize];
        let n = bytes.len();
        let field = u128::from(mask(self.size)) << l.shift;
        let value = u128::from(raw & mask(self.size)) << l.shift;
        match self.byte_order {
            ByteOrder::LittleEndian => {
                for (i, b) in bytes.iter_mut().enumerate() {
                    let m = (field >> (8 * i)) as u8;
                    let v = (value >> (8 * i)) as u8;
                    *b = (*b & !m) | (v & m);
                }
            }
            ByteOrder::BigEndian => {
                for (i, b) in bytes.iter_mut().enumerate() {
                    let sh = 8 * (n - 1 - i);
                    let m = (field >> sh) as u8;
                    let v = (value >> sh) as u8;
                    *b = (*b & !m) | (v & m);
                }
            }
        }
    }

    /// Raw bits to physical value.
    #[inline]
    pub fn physical(&self, raw: u64) -> f64 {
        let x = match self.kind {
            ValueKind::Unsigned => raw as f64,
            ValueKind::Signed => {
                let sh = 64 - u32::from(self.size);
                (((raw << sh) as i64) >> sh) as f64
            }
            ValueKind::Float32 => f64::from(f32::from_bits(raw as u32)),
            ValueKind::Float64 => f64::from_bits(raw),
        };
        x * self.factor + self.offset
    }

    /// The raw value as a signed integer (sign-extended for signed signals), for value tables
    /// and multiplexer switches.
    #[inline]
    pub fn raw_integer(&self, raw: u64) -> i64 {
        match self.kind {
            ValueKind::Signed => {
                let sh = 64 - u32::from(self.size);
                ((raw << sh) as i64) >> sh
            }
            _ => raw as i64,
        }
    }

    /// True when `value` lies inside the DBC range (always true without one).
    #[inline]
    pub fn in_range(&self, value: f64) -> bool {
        match self.range {
            None => true,
            Some((lo, hi)) => {
                let tol = self.factor.abs() * 1e-6;
                value >= lo - tol && value <= hi + tol
            }
        }
    }

    /// True when `value` can be encoded: finite, inside the DBC range and the raw field.
    pub fn carries(&self, value: f64) -> bool {
        self.to_raw(value).is_ok()
    }

    /// True when `value` can be encoded and decodes to itself (within 1e-9): what integer
    /// codes (states, flags, bit sets) need, where a rounded value would be another code.
    pub fn carries_exactly(&self, value: f64) -> bool {
        self.to_raw(value)
            .is_ok_and(|raw| (self.physical(raw) - value).abs() <= 1e-9)
    }

    /// True when the raw field can hold `value` (rounded to the nearest raw step), whatever
    /// the DBC range says: the loader's check that a declared range is representable.
    pub(crate) fn field_holds(&self, value: f64) -> bool {
        value.is_finite() && self.field_raw(value).is_ok()
    }

    /// `value` rounded to the signal's decimals, trailing zeros dropped (so a raw span prints
    /// as 10.22, not 10.220000000000001, and 0 as 0); as Rust prints it when the factor has
    /// no decimal form.
    pub fn format_value(&self, value: f64) -> String {
        match self.decimals {
            Some(d) => {
                let s = format!("{value:.d$}", d = usize::from(d));
                if s.contains('.') {
                    s.trim_end_matches('0').trim_end_matches('.').to_string()
                } else {
                    s
                }
            }
            None => format!("{value}"),
        }
    }

    /// How the raw field is read, for messages: "10-bit signed", "32-bit float".
    pub fn field_description(&self) -> String {
        let kind = match self.kind {
            ValueKind::Unsigned => "unsigned",
            ValueKind::Signed => "signed",
            ValueKind::Float32 | ValueKind::Float64 => "float",
        };
        format!("{}-bit {kind}", self.size)
    }

    /// Physical value to raw bits, refusing what the DBC range or the raw field cannot hold.
    pub(crate) fn to_raw(&self, value: f64) -> Result<u64, RawError> {
        if !value.is_finite() {
            return Err(RawError::NotFinite);
        }
        if !self.in_range(value) {
            return Err(RawError::OutOfRange);
        }
        self.field_raw(value)
    }

    /// Physical value to raw bits, refusing only what the raw field cannot hold.
    fn field_raw(&self, value: f64) -> Result<u64, RawError> {
        let scaled = (value - self.offset) / self.factor;
        match self.kind {
            ValueKind::Float32 => {
                let f = scaled as f32;
                if !f.is_finite() {
                    return Err(RawError::NotRepresentable);
                }
                Ok(u64::from(f.to_bits()))
            }
            ValueKind::Float64 => Ok(scaled.to_bits()),
            ValueKind::Unsigned | ValueKind::Signed => {
                let r = round_half_away(scaled);
                let (lo, hi) = self.raw_limits();
                if !(r >= lo && r <= hi) {
                    return Err(RawError::NotRepresentable);
                }
                let raw = if self.kind == ValueKind::Signed {
                    (r as i64) as u64
                } else {
                    r as u64
                };
                Ok(raw & mask(self.size))
            }
        }
    }
}

/// `x.round()` (halves away from zero) without the library call, which costs more than the
/// rest of packing a signal: below 2^52 the integer part is exact as an i64 and the fraction
/// `x - trunc(x)` is exact too, so comparing it with 0.5 decides as `round` does; from 2^52 on
/// every f64 is an integer already. NaN and infinities are refused before this is reached.
#[inline]
fn round_half_away(x: f64) -> f64 {
    // 2^52. NaN never gets here (to_raw refuses it first); it would come back unchanged.
    const EXACT: f64 = 4_503_599_627_370_496.0;
    if x.is_nan() || x.abs() >= EXACT {
        return x;
    }
    let t = x as i64 as f64;
    let f = x - t;
    if f >= 0.5 {
        t + 1.0
    } else if f <= -0.5 {
        t - 1.0
    } else {
        t
    }
}

/// Why a physical value has no raw encoding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RawError {
    NotFinite,
    OutOfRange,
    NotRepresentable,
}

/// Decimal places that show `x` exactly, up to 9.
pub(crate) fn decimals_of(x: f64) -> Option<u8> {
    (0u8..=9).find(|&d| {
        let s = x * 10f64.powi(i32::from(d));
        (s - s.round()).abs() <= 1e-6
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sig(start: u64, size: u8, order: ByteOrder, kind: ValueKind, len: usize) -> SignalCodec {
        SignalCodec {
            name: "S".into(),
            unit: String::new(),
            start_bit: start as u16,
            size,
            byte_order: order,
            kind,
            factor: 1.0,
            offset: 0.0,
            range: None,
            mux: MuxRole::Plain,
            role: SignalRole::Data,
            value_table: vec![],
            comment: None,
            layout: Layout::new(start, u64::from(size), order, len).expect("fits"),
            decimals: Some(0),
        }
    }

    /// A reproducible stream of test bits (xorshift64).
    fn xorshift(seed: u64) -> impl FnMut() -> u64 {
        let mut state = seed;
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        }
    }

    fn put(s: &SignalCodec, len: usize, raw: u64) -> Vec<u8> {
        let mut d = vec![0u8; len];
        s.insert(&mut d, raw);
        d
    }

    // Closed-form layouts from the DBC bit-numbering definition.
    #[test]
    fn motorola_sawtooth_layouts() {
        let s = sig(7, 16, ByteOrder::BigEndian, ValueKind::Unsigned, 8);
        assert_eq!(put(&s, 2, 0x1234), vec![0x12, 0x34]);
        let s = sig(3, 8, ByteOrder::BigEndian, ValueKind::Unsigned, 2);
        assert_eq!(put(&s, 2, 0xAB), vec![0x0A, 0xB0]);
        let s = sig(15, 12, ByteOrder::BigEndian, ValueKind::Unsigned, 3);
        assert_eq!(put(&s, 3, 0xABC), vec![0x00, 0xAB, 0xC0]);
        let s = sig(0, 1, ByteOrder::BigEndian, ValueKind::Unsigned, 1);
        assert_eq!(put(&s, 1, 1), vec![0x01]);
        // 12 bits starting at bit 5 of byte 0: bits 5..0 of byte 0 then 7..2 of byte 1.
        let s = sig(5, 12, ByteOrder::BigEndian, ValueKind::Unsigned, 2);
        assert_eq!(put(&s, 2, 0xFFF), vec![0x3F, 0xFC]);
        assert_eq!(put(&s, 2, 0x801), vec![0x20, 0x04]);
        // Does not fit: MSB at bit 0 of byte 0, 9 bits need byte 1 which the frame lacks.
        assert!(Layout::new(0, 9, ByteOrder::BigEndian, 1).is_none());
        assert!(Layout::new(0, 9, ByteOrder::BigEndian, 2).is_some());
        // 64-bit Motorola signal across all eight bytes.
        let s = sig(7, 64, ByteOrder::BigEndian, ValueKind::Unsigned, 8);
        let d = put(&s, 8, 0x0102_0304_0506_0708);
        assert_eq!(d, vec![1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(s.extract(&d), 0x0102_0304_0506_0708);
    }

    #[test]
    fn intel_layouts() {
        let s = sig(0, 16, ByteOrder::LittleEndian, ValueKind::Unsigned, 2);
        assert_eq!(put(&s, 2, 0x1234), vec![0x34, 0x12]);
        let s = sig(4, 8, ByteOrder::LittleEndian, ValueKind::Unsigned, 2);
        assert_eq!(put(&s, 2, 0xAB), vec![0xB0, 0x0A]);
        let s = sig(12, 13, ByteOrder::LittleEndian, ValueKind::Unsigned, 4);
        assert_eq!(put(&s, 4, 0x1FFF), vec![0x00, 0xF0, 0xFF, 0x01]);
        assert!(Layout::new(60, 5, ByteOrder::LittleEndian, 8).is_none());
        let s = sig(0, 64, ByteOrder::LittleEndian, ValueKind::Unsigned, 8);
        let d = put(&s, 8, 0x0102_0304_0506_0708);
        assert_eq!(d, vec![8, 7, 6, 5, 4, 3, 2, 1]);
    }

    #[test]
    fn insert_keeps_neighbouring_bits() {
        let s = sig(3, 8, ByteOrder::BigEndian, ValueKind::Unsigned, 2);
        let mut d = vec![0xFF, 0xFF];
        s.insert(&mut d, 0);
        assert_eq!(d, vec![0xF0, 0x0F]);
        let s = sig(4, 8, ByteOrder::LittleEndian, ValueKind::Unsigned, 2);
        let mut d = vec![0xFF, 0xFF];
        s.insert(&mut d, 0);
        assert_eq!(d, vec![0x0F, 0xF0]);
    }

    #[test]
    fn signed_values_sign_extend() {
        let s = sig(0, 12, ByteOrder::LittleEndian, ValueKind::Signed, 2);
        assert_eq!(s.physical(0x800), -2048.0);
        assert_eq!(s.physical(0xFFF), -1.0);
        assert_eq!(s.physical(0x7FF), 2047.0);
        assert_eq!(s.to_raw(-1.0), Ok(0xFFF));
        assert_eq!(s.to_raw(-2049.0), Err(RawError::NotRepresentable));
        assert_eq!(s.to_raw(2048.0), Err(RawError::NotRepresentable));
        assert_eq!(s.to_raw(f64::NAN), Err(RawError::NotFinite));
    }

    #[test]
    fn occupancy_matches_insert() {
        for &(order, start, size) in &[
            (ByteOrder::BigEndian, 5u64, 12u8),
            (ByteOrder::BigEndian, 7, 64),
            (ByteOrder::LittleEndian, 12, 13),
            (ByteOrder::LittleEndian, 3, 1),
        ] {
            let s = sig(start, size, order, ValueKind::Unsigned, 8);
            let d = put(&s, 8, u64::MAX);
            let occ = s.layout.occupancy(size, order);
            for (byte, &b) in d.iter().enumerate() {
                for bit in 0..8 {
                    let n = byte * 8 + bit;
                    let set = occ[n / 64] >> (n % 64) & 1 == 1;
                    assert_eq!(set, b >> bit & 1 == 1, "{order:?} {start}|{size} bit {n}");
                }
            }
        }
    }

    // The word path must read and write exactly the bits the byte loop does, for every start
    // bit, size and order that fits a 64-byte payload (the byte loop is checked against the
    // DBC definition by the closed-form layouts above).
    #[test]
    fn word_path_matches_byte_loop_for_every_layout() {
        let mut next = xorshift(0x9E37_79B9_7F4A_7C15);
        let mut words = 0;
        for order in [ByteOrder::LittleEndian, ByteOrder::BigEndian] {
            for size in 1..=64u8 {
                for start in 0..(PADDED as u64 * 8) {
                    let Some(layout) = Layout::new(start, u64::from(size), order, PADDED) else {
                        continue;
                    };
                    let mut s = sig(0, 1, order, ValueKind::Unsigned, 1);
                    s.size = size;
                    s.layout = layout;
                    words += usize::from(layout.word_shift.is_some());
                    let mut buf = [0u8; PADDED];
                    buf.iter_mut().for_each(|b| *b = next() as u8);
                    assert_eq!(
                        s.extract_padded(&buf),
                        s.extract(&buf),
                        "{order:?} {start}|{size}"
                    );
                    let raw = next() & mask(size);
                    let (mut a, mut b) = (buf, buf);
                    s.insert_padded(&mut a, raw);
                    s.insert(&mut b, raw);
                    assert_eq!(a, b, "{order:?} {start}|{size} insert");
                    assert_eq!(
                        s.extract_padded(&a),
                        raw,
                        "{order:?} {start}|{size} round trip"
                    );
                }
            }
        }
        // Most layouts take the word path; the rest (more than 8 bytes, or near byte 63)
        // the byte loop.
        assert!(words > 30_000, "{words} layouts on the word path");
    }

    // The library's round is the reference: halves, their neighbours, negatives, signed
    // zeros, the 2^52 edge and a spread of magnitudes.
    #[test]
    fn round_half_away_is_round() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.49999999999999994,
        ];
        xs.extend([
            -0.49999999999999994,
            4503599627370495.5,
            -4503599627370495.5,
        ]);
        xs.extend([
            4503599627370496.0,
            9007199254740993.0,
            1e300,
            -1e300,
            f64::MIN_POSITIVE,
        ]);
        let mut next = xorshift(0x2545_F491_4F6C_DD1D);
        for _ in 0..200_000 {
            let state = next();
            let mag = 10f64.powi((state % 19) as i32 - 3);
            let x = ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * mag;
            xs.extend([x, x.trunc() + 0.5, x.trunc() - 0.5]);
        }
        for x in xs {
            let (a, b) = (round_half_away(x), x.round());
            assert!(
                a == b && a.is_sign_negative() == b.is_sign_negative() || a == 0.0 && b == 0.0,
                "{x:e}: {a} vs {b}"
            );
        }
    }

    #[test]
    fn decimals_follow_factor() {
        assert_eq!(decimals_of(0.01), Some(2));
        assert_eq!(decimals_of(0.001), Some(3));
        assert_eq!(decimals_of(50.0), Some(0));
        assert_eq!(decimals_of(0.02), Some(2));
        assert_eq!(decimals_of(1.0 / 3.0), None);
    }
}
