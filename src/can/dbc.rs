//! Loading a DBC file (parsed by the `can-dbc` crate) and compiling its messages into
//! [`MessageCodec`]s.
//!
//! What is read from the DBC, beyond messages and signals:
//!
//! - `GenMsgCycleTime` (message attribute, ms): the cycle time used for staleness.
//! - `DataID` (message attribute, 0..65535): the data ID folded into the CRC
//!   (see [`crate::can::crc`]); its `BA_DEF_DEF_` default applies when a message has none.
//! - `SignalRole` (signal attribute, `ENUM "none","counter","crc"`): marks the alive counter
//!   and CRC signals. A signal without an explicit `BA_ "SignalRole"` is recognised by name:
//!   `COUNTER` or `*_COUNTER` is the counter, `CRC`, `*_CRC` or `*CHECKSUM*` the CRC.
//! - `SIG_VALTYPE_` for IEEE float signals, `VAL_` value tables, `CM_` comments.
//!
//! Refused at load, with an error naming the message and signal: identifiers that do not fit
//! 11/29 bits, payload lengths that are not CAN/CAN FD lengths, signals that do not fit the
//! payload or overlap, `[min|max]` ranges the raw field cannot hold, zero factors, more than one counter/CRC/multiplexer switch, a CRC that
//! is not one whole byte, a counter wider than 8 bits, and extended (nested) multiplexing.

use std::collections::HashMap;
use std::path::Path;

use can_dbc::{
    AttributeDefinition, AttributeValue, AttributeValueType, MessageId, MultiplexIndicator,
    NumericValue, SignalExtendedValueType,
};

use super::codec::MessageCodec;
use super::frame::FD_LENGTHS;
use super::signal::{decimals_of, ByteOrder, Layout, MuxRole, SignalCodec, SignalRole, ValueKind};

/// A loaded DBC: its messages compiled, in file order.
#[derive(Clone, Debug)]
pub struct Dbc {
    messages: Vec<MessageCodec>,
    nodes: Vec<String>,
    by_id: HashMap<(u32, bool), usize>,
}

/// Why a DBC could not be loaded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DbcError {
    /// The file could not be read.
    #[error("{path}: {reason}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's reason.
        reason: String,
    },
    /// The text is not valid DBC syntax.
    #[error("DBC syntax error{}: {reason}", position(*line, *column))]
    Syntax {
        /// 1-based line, when the parser gives one.
        line: Option<usize>,
        /// 1-based column, when the parser gives one.
        column: Option<usize>,
        /// What the parser expected.
        reason: String,
    },
    /// A message is not usable.
    #[error("message {message}: {reason}")]
    Message {
        /// The message name.
        message: String,
        /// What is wrong.
        reason: String,
    },
    /// A signal is not usable.
    #[error("message {message}, signal {signal}: {reason}")]
    Signal {
        /// The message name.
        message: String,
        /// The signal name.
        signal: String,
        /// What is wrong.
        reason: String,
    },
    /// Two messages share an identifier or a name.
    #[error("duplicate message {what}")]
    Duplicate {
        /// The identifier or name.
        what: String,
    },
    /// The bytes are not DBC text (binary data, an unknown encoding, or too large).
    #[error("{reason}")]
    NotText {
        /// What is wrong.
        reason: String,
    },
    /// A file's content is not a usable DBC ([`Dbc::from_file`]: every error names the file
    /// once, so callers add no path of their own).
    #[error("{path}: {error}")]
    File {
        /// The path given.
        path: String,
        /// What is wrong with the content.
        error: Box<DbcError>,
    },
}

fn position(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(" at line {l}, column {c}"),
        (Some(l), None) => format!(" at line {l}"),
        _ => String::new(),
    }
}

impl Dbc {
    /// Reads and compiles a DBC file. UTF-8 is expected; a file that is not UTF-8 is read as
    /// Windows-1252, the encoding DBC editors commonly write. Files over
    /// [`MAX_DBC_BYTES`](super::file::MAX_DBC_BYTES) are refused before reading. Every error
    /// names the path once: [`DbcError::Io`] when the file cannot be read (unavailable), else
    /// [`DbcError::File`] around what is wrong with its content.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Dbc, DbcError> {
        let path = path.as_ref();
        let parsed = match super::file::read_capped(path, super::file::MAX_DBC_BYTES) {
            Ok(bytes) => Self::from_bytes(&bytes),
            // Too large: the file was there and is refused for what it is, not unavailable.
            Err(e) if e.kind() == std::io::ErrorKind::InvalidData => Err(DbcError::NotText {
                reason: e.to_string(),
            }),
            Err(e) => {
                return Err(DbcError::Io {
                    path: path.display().to_string(),
                    reason: e.to_string(),
                })
            }
        };
        parsed.map_err(|e| DbcError::File {
            path: path.display().to_string(),
            error: Box::new(e),
        })
    }

    /// Compiles a DBC file's bytes, decoded as [`Self::from_file`] does. Refuses binary data
    /// (control bytes other than tab, line and form feeds) before parsing.
    pub fn from_bytes(bytes: &[u8]) -> Result<Dbc, DbcError> {
        let not_text = |reason: String| DbcError::NotText { reason };
        if let Some(i) = bytes
            .iter()
            .position(|&b| b < 0x20 && !matches!(b, b'\t' | b'\n' | 0x0b | 0x0c | b'\r'))
        {
            return Err(not_text(format!(
                "not a DBC text file (control byte {:#04x} at offset {i})",
                bytes[i]
            )));
        }
        match std::str::from_utf8(bytes) {
            Ok(text) => Self::parse(text),
            Err(_) => match can_dbc::decode_cp1252(bytes) {
                Some(text) => Self::parse(&text),
                None => Err(not_text("neither UTF-8 nor Windows-1252 text".into())),
            },
        }
    }

    /// Parses and compiles DBC text.
    pub fn parse(text: &str) -> Result<Dbc, DbcError> {
        check_message_ids(text)?;
        let ast = can_dbc::Dbc::try_from(text).map_err(syntax_error)?;
        let mut messages = Vec::with_capacity(ast.messages.len());
        let mut by_id = HashMap::new();
        let mut names = HashMap::new();
        for m in &ast.messages {
            let codec = compile_message(&ast, m)?;
            if by_id
                .insert((codec.id, codec.extended), messages.len())
                .is_some()
            {
                return Err(DbcError::Duplicate {
                    what: format!("identifier {:#x}", codec.id),
                });
            }
            if names.insert(codec.name.clone(), ()).is_some() {
                return Err(DbcError::Duplicate {
                    what: format!("name {}", codec.name),
                });
            }
            messages.push(codec);
        }
        Ok(Dbc {
            messages,
            nodes: ast.nodes.iter().map(|n| n.0.clone()).collect(),
            by_id,
        })
    }

    /// All messages, in DBC order.
    pub fn messages(&self) -> &[MessageCodec] {
        &self.messages
    }

    /// Node names from `BU_`.
    pub fn nodes(&self) -> &[String] {
        &self.nodes
    }

    /// A message by name.
    pub fn message(&self, name: &str) -> Option<&MessageCodec> {
        self.messages.iter().find(|m| m.name == name)
    }

    /// A message by identifier and format.
    pub fn message_by_id(&self, id: u32, extended: bool) -> Option<&MessageCodec> {
        self.by_id.get(&(id, extended)).map(|&i| &self.messages[i])
    }

    /// Index into [`Self::messages`] of the message with this identifier.
    pub fn message_index(&self, id: u32, extended: bool) -> Option<usize> {
        self.by_id.get(&(id, extended)).copied()
    }

    /// Encodes a message by name from `(signal name, value)` pairs (see
    /// [`MessageCodec::encode_named`]).
    pub fn encode_named(
        &self,
        message: &str,
        values: &[(&str, f64)],
        counter: u8,
    ) -> Result<super::Frame, super::EncodeError> {
        self.message(message)
            .ok_or_else(|| super::EncodeError::UnknownMessage {
                message: message.to_string(),
            })?
            .encode_named(values, counter)
    }

    /// Decodes a frame of any message of the DBC to its name and `(signal, value)` pairs
    /// (see [`MessageCodec::decode_named`]).
    #[allow(clippy::type_complexity)]
    pub fn decode_named(
        &self,
        frame: &super::Frame,
    ) -> Result<(&str, Vec<(&str, f64)>), super::DecodeError> {
        let m = self
            .message_by_id(frame.id(), frame.is_extended())
            .ok_or(super::DecodeError::UnknownId { id: frame.id() })?;
        Ok((m.name(), m.decode_named(frame)?))
    }
}

/// can-dbc stores a standard identifier as `u16` and silently truncates larger numbers, so
/// identifiers are checked on the text first.
fn check_message_ids(text: &str) -> Result<(), DbcError> {
    for line in text.lines() {
        let mut words = line.split_whitespace();
        if words.next() != Some("BO_") {
            continue;
        }
        let (Some(id), Some(name)) = (words.next(), words.next()) else {
            continue; // the parser reports the syntax error with its position
        };
        let Ok(id) = id.parse::<u64>() else { continue };
        let name = name.trim_end_matches(':').to_string();
        let ok = if id & (1 << 31) != 0 {
            id <= u64::from(u32::MAX) && id & 0x1FFF_FFFF == id & !(1 << 31)
        } else {
            id <= 0x7FF
        };
        if !ok {
            return Err(DbcError::Message {
                message: name,
                reason: format!(
                    "identifier {id} fits neither 11 bits nor 29 bits with the extended flag (bit 31)"
                ),
            });
        }
    }
    Ok(())
}

/// Turns the parser's multi-line report into one line with its position.
fn syntax_error(e: can_dbc::DbcError) -> DbcError {
    let text = e.to_string();
    let mut line = None;
    let mut column = None;
    let mut reason = None;
    for l in text.lines() {
        let t = l.trim();
        if let Some(pos) = t.strip_prefix("--> ") {
            let mut it = pos.split(':');
            line = it.next().and_then(|x| x.trim().parse().ok());
            column = it.next().and_then(|x| x.trim().parse().ok());
        } else if let Some(r) = t.strip_prefix("= ") {
            reason = Some(r.to_string());
        }
    }
    DbcError::Syntax {
        line,
        column,
        reason: reason.unwrap_or_else(|| text.lines().next().unwrap_or("").to_string()),
    }
}

fn numeric(v: &NumericValue) -> f64 {
    match *v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

fn attr_number(v: &AttributeValue) -> Option<f64> {
    match v {
        AttributeValue::Uint(u) => Some(*u as f64),
        AttributeValue::Int(i) => Some(*i as f64),
        AttributeValue::Double(d) => Some(*d),
        AttributeValue::String(s) => s.trim().parse().ok(),
    }
}

/// The name of an enum attribute value, given as an index (`BA_`) or a string (`BA_DEF_DEF_`).
fn enum_value(ast: &can_dbc::Dbc, attr: &str, v: &AttributeValue) -> Option<String> {
    let choices = ast.attribute_definitions.iter().find_map(|d| match d {
        AttributeDefinition::Signal(n, AttributeValueType::Enum(c))
        | AttributeDefinition::Message(n, AttributeValueType::Enum(c))
        | AttributeDefinition::Plain(n, AttributeValueType::Enum(c))
            if n == attr =>
        {
            Some(c)
        }
        _ => None,
    });
    match v {
        AttributeValue::String(s) => Some(s.clone()),
        other => {
            let i = attr_number(other)?;
            choices?.get(i as usize).cloned()
        }
    }
}

fn compile_message(ast: &can_dbc::Dbc, m: &can_dbc::Message) -> Result<MessageCodec, DbcError> {
    let msg_err = |reason: String| DbcError::Message {
        message: m.name.clone(),
        reason,
    };
    let (id, extended) = match m.id {
        MessageId::Standard(id) if id <= 0x7FF => (u32::from(id), false),
        MessageId::Standard(id) => {
            return Err(msg_err(format!(
                "standard identifier {id:#x} exceeds 11 bits"
            )))
        }
        MessageId::Extended(id) => (id, true),
    };
    let len = m.size as usize;
    if !(len <= 8 || FD_LENGTHS.contains(&len)) {
        return Err(msg_err(format!(
            "payload length {len} is not a CAN (0..8) or CAN FD length"
        )));
    }

    let extended_mux = ast
        .extended_multiplex
        .iter()
        .filter(|x| x.message_id == m.id)
        .collect::<Vec<_>>();

    let mut signals = Vec::with_capacity(m.signals.len());
    for s in &m.signals {
        let sig_err = |reason: String| DbcError::Signal {
            message: m.name.clone(),
            signal: s.name.clone(),
            reason,
        };
        let byte_order = match s.byte_order {
            can_dbc::ByteOrder::LittleEndian => ByteOrder::LittleEndian,
            can_dbc::ByteOrder::BigEndian => ByteOrder::BigEndian,
        };
        let kind = match ast.extended_value_type_for_signal(m.id, &s.name) {
            Some(SignalExtendedValueType::IEEEfloat32Bit) => ValueKind::Float32,
            Some(SignalExtendedValueType::IEEEdouble64bit) => ValueKind::Float64,
            _ => match s.value_type {
                can_dbc::ValueType::Signed => ValueKind::Signed,
                can_dbc::ValueType::Unsigned => ValueKind::Unsigned,
            },
        };
        match kind {
            ValueKind::Float32 if s.size != 32 => {
                return Err(sig_err(format!(
                    "a float32 signal needs 32 bits, not {}",
                    s.size
                )))
            }
            ValueKind::Float64 if s.size != 64 => {
                return Err(sig_err(format!(
                    "a float64 signal needs 64 bits, not {}",
                    s.size
                )))
            }
            _ => {}
        }
        if s.size == 0 || s.size > 64 {
            return Err(sig_err(format!("size {} bits is not 1..64", s.size)));
        }
        let layout = Layout::new(s.start_bit, s.size, byte_order, len).ok_or_else(|| {
            sig_err(format!(
                "{}|{}@{} does not fit the {len}-byte payload",
                s.start_bit,
                s.size,
                if byte_order == ByteOrder::LittleEndian {
                    1
                } else {
                    0
                }
            ))
        })?;
        if !(s.factor.is_finite() && s.factor != 0.0 && s.offset.is_finite()) {
            return Err(sig_err(format!(
                "factor {} and offset {} must be finite, factor non-zero",
                s.factor, s.offset
            )));
        }
        let (min, max) = (numeric(&s.min), numeric(&s.max));
        let range = if min == 0.0 && max == 0.0 {
            None
        } else if min <= max {
            Some((min, max))
        } else {
            return Err(sig_err(format!("minimum {min} exceeds maximum {max}")));
        };
        let mux = match s.multiplexer_indicator {
            MultiplexIndicator::Plain => MuxRole::Plain,
            MultiplexIndicator::Multiplexor => MuxRole::Multiplexor,
            MultiplexIndicator::MultiplexedSignal(k) => MuxRole::Multiplexed(k),
            MultiplexIndicator::MultiplexorAndMultiplexedSignal(_) => {
                return Err(sig_err(
                    "nested (extended) multiplexing is not supported".into(),
                ))
            }
        };
        for x in extended_mux.iter().filter(|x| x.signal_name == s.name) {
            let simple = matches!(mux, MuxRole::Multiplexed(k)
                if x.mappings.iter().all(|r| r.min_value == k && r.max_value == k));
            if !simple {
                return Err(sig_err(
                    "extended multiplexing (SG_MUL_VAL_ ranges) is not supported".into(),
                ));
            }
        }
        let role = signal_role(ast, m.id, &s.name).map_err(&sig_err)?;
        let value_table = ast
            .value_descriptions_for_signal(m.id, &s.name)
            .map(|v| v.iter().map(|d| (d.id, d.description.clone())).collect())
            .unwrap_or_default();
        let decimals = match kind {
            ValueKind::Float32 | ValueKind::Float64 => None,
            _ => decimals_of(s.factor)
                .zip(decimals_of(s.offset))
                .map(|(a, b)| a.max(b)),
        };
        let signal = SignalCodec {
            name: s.name.clone(),
            unit: s.unit.clone(),
            start_bit: s.start_bit as u16,
            size: s.size as u8,
            byte_order,
            kind,
            factor: s.factor,
            offset: s.offset,
            range,
            mux,
            role,
            value_table,
            comment: ast.signal_comment(m.id, &s.name).map(str::to_string),
            layout,
            decimals,
        };
        check_range_fits(&signal).map_err(&sig_err)?;
        signals.push(signal);
    }

    check_names_and_overlap(&m.name, &signals)?;

    let mut counter = None;
    let mut crc = None;
    let mut multiplexor = None;
    for (i, s) in signals.iter().enumerate() {
        let sig_err = |reason: &str| DbcError::Signal {
            message: m.name.clone(),
            signal: s.name.clone(),
            reason: reason.to_string(),
        };
        if s.mux == MuxRole::Multiplexor {
            if multiplexor.replace(i).is_some() {
                return Err(sig_err("a second multiplexer switch (M) is not supported"));
            }
            if !matches!(s.kind, ValueKind::Unsigned | ValueKind::Signed) {
                return Err(sig_err("a multiplexer switch must be an integer"));
            }
        }
        match s.role {
            SignalRole::Data => {}
            SignalRole::Counter => {
                if counter.replace(i).is_some() {
                    return Err(sig_err("a second alive counter signal"));
                }
                if s.kind != ValueKind::Unsigned || s.size > 8 || s.mux != MuxRole::Plain {
                    return Err(sig_err(
                        "the alive counter must be a plain unsigned signal of at most 8 bits",
                    ));
                }
            }
            SignalRole::Crc => {
                if crc.replace(i).is_some() {
                    return Err(sig_err("a second CRC signal"));
                }
                let aligned = match s.byte_order {
                    ByteOrder::LittleEndian => s.start_bit % 8 == 0,
                    ByteOrder::BigEndian => s.start_bit % 8 == 7,
                };
                if s.kind != ValueKind::Unsigned
                    || s.size != 8
                    || !aligned
                    || s.mux != MuxRole::Plain
                {
                    return Err(sig_err(
                        "the CRC must be a plain unsigned 8-bit signal filling one whole byte",
                    ));
                }
            }
        }
    }
    if multiplexor.is_none() {
        if let Some(s) = signals
            .iter()
            .find(|s| matches!(s.mux, MuxRole::Multiplexed(_)))
        {
            return Err(DbcError::Signal {
                message: m.name.clone(),
                signal: s.name.clone(),
                reason: "multiplexed signal in a message without a multiplexer switch".into(),
            });
        }
    }
    let crc_byte = crc.map_or(0, |i| usize::from(signals[i].layout.first_byte));

    let cycle_time_ms = match ast.resolved_message_attribute(m.id, "GenMsgCycleTime") {
        Some(v) => match attr_number(v) {
            Some(x) if (0.0..=f64::from(u32::MAX)).contains(&x) => {
                Some(x as u32).filter(|&t| t > 0)
            }
            _ => {
                return Err(msg_err(format!(
                    "GenMsgCycleTime {v:?} is not a number of ms"
                )))
            }
        },
        None => None,
    };
    let data_id = match ast.resolved_message_attribute(m.id, "DataID") {
        Some(v) => match attr_number(v) {
            Some(x) if (0.0..=65535.0).contains(&x) && x.fract() == 0.0 => Some(x as u16),
            _ => return Err(msg_err(format!("DataID {v:?} is not an integer 0..65535"))),
        },
        None => None,
    };

    Ok(MessageCodec {
        name: m.name.clone(),
        id,
        extended,
        dlc: len as u8,
        cycle_time_ms,
        data_id,
        transmitter: m.transmitter.clone(),
        comment: ast.message_comment(m.id).map(str::to_string),
        signals,
        counter,
        crc,
        crc_byte,
        multiplexor,
    })
}

/// A declared `[min|max]` must lie inside what the raw field can hold: the encoder accepts
/// every value inside the range, so a wider range would let through values it cannot send.
fn check_range_fits(s: &SignalCodec) -> Result<(), String> {
    let Some((min, max)) = s.range else {
        return Ok(());
    };
    if s.field_holds(min) && s.field_holds(max) {
        return Ok(());
    }
    let (lo, hi) = s.raw_span();
    Err(format!(
        "range [{min}, {max}] does not fit the {} field, which holds [{}, {}]",
        s.field_description(),
        s.format_value(lo),
        s.format_value(hi)
    ))
}

fn signal_role(ast: &can_dbc::Dbc, id: MessageId, name: &str) -> Result<SignalRole, String> {
    if let Some(v) = ast.signal_attribute(id, name, "SignalRole") {
        return match enum_value(ast, "SignalRole", v).as_deref() {
            Some("none") => Ok(SignalRole::Data),
            Some("counter") => Ok(SignalRole::Counter),
            Some("crc") => Ok(SignalRole::Crc),
            other => Err(format!(
                "SignalRole {other:?} is not one of \"none\", \"counter\", \"crc\""
            )),
        };
    }
    let upper = name.to_ascii_uppercase();
    Ok(if upper == "COUNTER" || upper.ends_with("_COUNTER") {
        SignalRole::Counter
    } else if upper == "CRC" || upper.ends_with("_CRC") || upper.contains("CHECKSUM") {
        SignalRole::Crc
    } else {
        SignalRole::Data
    })
}

/// Signal names must be unique, and signals that can be in the same frame must not share bits.
fn check_names_and_overlap(message: &str, signals: &[SignalCodec]) -> Result<(), DbcError> {
    let occ: Vec<[u64; 8]> = signals
        .iter()
        .map(|s| s.layout.occupancy(s.size, s.byte_order))
        .collect();
    for (i, a) in signals.iter().enumerate() {
        for (j, b) in signals.iter().enumerate().skip(i + 1) {
            if a.name == b.name {
                return Err(DbcError::Signal {
                    message: message.to_string(),
                    signal: a.name.clone(),
                    reason: "defined twice".into(),
                });
            }
            let together = match (a.mux, b.mux) {
                (MuxRole::Multiplexed(x), MuxRole::Multiplexed(y)) => x == y,
                _ => true,
            };
            if together && occ[i].iter().zip(&occ[j]).any(|(x, y)| x & y != 0) {
                return Err(DbcError::Signal {
                    message: message.to_string(),
                    signal: b.name.clone(),
                    reason: format!("overlaps signal {}", a.name),
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "VERSION \"\"\nNS_ :\nBS_:\nBU_: A\n";

    fn err(body: &str) -> String {
        Dbc::parse(&format!("{HEAD}{body}"))
            .expect_err("should be refused")
            .to_string()
    }

    #[test]
    fn imcd_contract_loads() {
        let dbc =
            Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc")).expect("imcd.dbc");
        type Row<'a> = (&'a str, u32, usize, Option<u32>, Option<u16>);
        let ids: Vec<Row> = dbc
            .messages()
            .iter()
            .map(|m| (m.name(), m.id(), m.dlc(), m.cycle_time_ms(), m.data_id()))
            .collect();
        assert_eq!(
            ids,
            vec![
                ("ACTUATOR_CMD", 0x100, 6, Some(10), Some(0x1101)),
                ("CRUISE_CMD", 0x110, 4, Some(100), Some(0x1102)),
                ("WHEEL_SPEEDS", 0x200, 8, Some(10), Some(0x1103)),
                ("VEHICLE_DYNAMICS", 0x210, 8, Some(10), Some(0x1104)),
                ("IMCD_STATUS", 0x300, 8, Some(100), Some(0x1105)),
            ]
        );
        assert_eq!(dbc.nodes(), ["IMCD", "PLANT", "DRIVER"]);
        for m in dbc.messages() {
            assert!(!m.is_extended());
            let c = m.counter_index().expect("counter");
            let k = m.crc_index().expect("crc");
            assert_eq!(m.signals()[c].name(), "COUNTER");
            assert_eq!(m.signals()[k].name(), "CRC");
            assert_eq!(m.counter_modulus(), Some(16));
            assert!(m.comment().is_some_and(|c| c.contains("CRC-8/SAE-J1850")));
        }
        let s = &dbc.message("CRUISE_CMD").unwrap().signals()[3];
        assert_eq!(s.name(), "STRUCTURE");
        assert_eq!(s.value_name(1), Some("2-DOF"));
    }

    #[test]
    fn signal_role_attribute_overrides_names() {
        let dbc = Dbc::parse(&format!(
            "{HEAD}BO_ 1 M: 2 A\n SG_ SEQ : 0|4@1+ (1,0) [0|15] \"\" A\n SG_ FOO_CRC : 8|8@1+ (1,0) [0|0] \"\" A\n\
             BA_DEF_ SG_ \"SignalRole\" ENUM \"none\",\"counter\",\"crc\";\nBA_DEF_DEF_ \"SignalRole\" \"none\";\n\
             BA_ \"SignalRole\" SG_ 1 SEQ 1;\nBA_ \"SignalRole\" SG_ 1 FOO_CRC 0;\n"
        ))
        .expect("parse");
        let m = dbc.message("M").unwrap();
        assert_eq!(m.counter_index(), Some(0));
        assert_eq!(m.crc_index(), None, "explicit none beats the name");
        assert_eq!(m.data_id(), None);
    }

    #[test]
    fn name_fallback_finds_counter_and_checksum() {
        let dbc = Dbc::parse(&format!(
            "{HEAD}BO_ 1 M: 2 A\n SG_ M_COUNTER : 0|4@1+ (1,0) [0|15] \"\" A\n SG_ CHECKSUM : 8|8@1+ (1,0) [0|0] \"\" A\n"
        ))
        .expect("parse");
        let m = dbc.message("M").unwrap();
        assert_eq!((m.counter_index(), m.crc_index()), (Some(0), Some(1)));
    }

    #[test]
    fn syntax_error_is_one_line_with_position() {
        let e = err("BO_ 1 M: 2 A\n SG_ X : 0|8@1+ (1,0) [0|0 \"\" A\n");
        assert!(e.starts_with("DBC syntax error at line 6, column"), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }

    #[test]
    fn bad_layouts_are_refused_naming_the_signal() {
        let e = err("BO_ 1 M: 2 A\n SG_ X : 10|8@1+ (1,0) [0|0] \"\" A\n");
        assert_eq!(
            e,
            "message M, signal X: 10|8@1 does not fit the 2-byte payload"
        );
        let e = err("BO_ 1 M: 1 A\n SG_ X : 0|9@0+ (1,0) [0|0] \"\" A\n");
        assert!(e.contains("signal X") && e.contains("does not fit"), "{e}");
        let e = err("BO_ 1 M: 2 A\n SG_ X : 0|8@1+ (1,0) [0|0] \"\" A\n SG_ Y : 7|2@1+ (1,0) [0|0] \"\" A\n");
        assert_eq!(e, "message M, signal Y: overlaps signal X");
        let e = err("BO_ 1 M: 2 A\n SG_ X : 0|8@1+ (0,0) [0|0] \"\" A\n");
        assert!(e.contains("factor non-zero"), "{e}");
        let e = err("BO_ 1 M: 2 A\n SG_ X_CRC : 4|8@1+ (1,0) [0|0] \"\" A\n");
        assert!(e.contains("one whole byte"), "{e}");
        let e = err("BO_ 2048 M: 2 A\n SG_ X : 0|8@1+ (1,0) [0|0] \"\" A\n");
        assert!(e.starts_with("message M: identifier 2048"), "{e}");
        let e = err("BO_ 1 M: 9 A\n");
        assert!(e.contains("payload length 9"), "{e}");
        let e = err("BO_ 1 M: 2 A\n SG_ X m1 : 0|8@1+ (1,0) [0|0] \"\" A\n");
        assert!(e.contains("without a multiplexer switch"), "{e}");
        let e = err("BO_ 1 M: 2 A\n SG_ X : 0|8@1+ (1,0) [0|0] \"\" A\nBO_ 1 N: 2 A\n");
        assert!(e.contains("duplicate message identifier 0x1"), "{e}");
    }

    #[test]
    fn ranges_the_raw_field_cannot_hold_are_refused() {
        // 10 bits signed at 0.02: the field holds -10.24..=10.22.
        let e = err("BO_ 1 M: 2 A\n SG_ E : 0|10@1- (0.02,0) [-100|100] \"m/s\" A\n");
        assert_eq!(
            e,
            "message M, signal E: range [-100, 100] does not fit the 10-bit signed field, which holds [-10.24, 10.22]"
        );
        let e = err("BO_ 1 M: 2 A\n SG_ X : 0|4@1+ (1,0) [0|255] \"\" A\n");
        assert!(e.starts_with("message M, signal X: range [0, 255]"), "{e}");
        let e = err("BO_ 1 M: 2 A\n SG_ X : 0|8@1+ (1,10) [0|100] \"\" A\n");
        assert!(e.contains("signal X") && e.contains("[10, 265]"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        // Exactly the field's span, a negative factor and half an LSB of slack all load.
        Dbc::parse(&format!(
            "{HEAD}BO_ 1 M: 4 A\n SG_ E : 0|10@1- (0.02,0) [-10.24|10.22] \"\" A\n SG_ N : 16|8@1+ (-1,0) [-255|0] \"\" A\n SG_ W : 24|8@1+ (0.01,0) [0|2.554] \"\" A\n"
        ))
        .expect("ranges inside the field load");
    }

    #[test]
    fn multiplexed_signals_may_share_bits() {
        let dbc = Dbc::parse(&format!(
            "{HEAD}BO_ 1 M: 2 A\n SG_ SW M : 0|8@1+ (1,0) [0|0] \"\" A\n SG_ P m0 : 8|8@1+ (1,0) [0|0] \"\" A\n SG_ Q m1 : 8|8@1- (1,0) [0|0] \"\" A\n"
        ))
        .expect("parse");
        assert_eq!(dbc.message("M").unwrap().multiplexor_index(), Some(0));
    }

    #[test]
    fn missing_file_names_the_path() {
        let e = Dbc::from_file("/nonexistent/x.dbc")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("/nonexistent/x.dbc: "), "{e}");
    }

    #[test]
    fn a_bad_file_is_named_once() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.dbc");
        std::fs::write(&p, "not a DBC\n").unwrap();
        let e = Dbc::from_file(&p).unwrap_err().to_string();
        let name = p.display().to_string();
        assert!(e.starts_with(&format!("{name}: ")), "{e}");
        assert_eq!(e.matches(&name).count(), 1, "{e}");
    }
}
