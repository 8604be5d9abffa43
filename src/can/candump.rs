//! candump log files (`candump -l`, replayed by `canplayer`): a streaming reader and a writer.
//!
//! One frame per line, as can-utils' `lib.c` prints them:
//!
//! ```text
//! (1436509052.249713) vcan0 123#DEADBEEF          classic, 11-bit id
//! (1436509052.249713) vcan0 12345678#00.11.22     classic, 29-bit id ('.' separators allowed)
//! (1436509052.249713) vcan0 123#R                 remote, DLC 0
//! (1436509052.249713) vcan0 123#R5                remote, DLC 5
//! (1436509052.249713) vcan0 123##5112233          CAN FD, flags nibble then data
//! (1436509052.249713) vcan0 20000080#0000000000000000   error frame (CAN_ERR_FLAG 0x20000000)
//! (1436509052.249713012) can1 123#11 T            9 fractional digits, direction from candump -x
//! ```
//!
//! Reading accepts 6 or 9 fractional digits, upper or lower case hex, any interface name
//! (padded with extra spaces as candump does for several interfaces), an optional trailing
//! `R`/`T` direction, the raw DLC suffix `_9`..`_F` of an 8-byte classic frame (accepted and
//! dropped: [`Frame`] has no place for it), and skips blank lines and candump's `DROPCOUNT:`
//! notices (counted in [`LogReader::dropcount_lines`]). CAN XL frames are refused.
//! A malformed *last* line is reported as [`LogError::Truncated`], not
//! [`LogError::Malformed`]: candump killed by a power loss leaves a log cut mid-line (or ending
//! in a filesystem's unwritten NULs), and the lines before it are good. Callers choose whether
//! to accept such a log.
//! The FD flags nibble is bit 0 BRS, bit 1 ESI, bit 2 FDF; other bits are ignored.
//!
//! Writing produces what current can-utils prints: seconds zero-padded to 10 digits, upper
//! case hex, no separators, the FD flags nibble with FDF (0x4) set, one space between fields.
//! What the writer writes, the reader reads back to the same records, and writing those again
//! gives the same bytes.

use std::io::{self, BufRead, Write};

use super::frame::{Frame, FrameKind};

/// One line of a candump log.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogRecord {
    /// Receive time, ns since the Unix epoch.
    pub t_ns: u64,
    /// Interface name.
    pub iface: String,
    /// The frame. For an error frame, the identifier holds the error class bits (the
    /// identifier without CAN_ERR_FLAG) and the data the error details.
    pub frame: Frame,
    /// True for a CAN error frame (identifier had CAN_ERR_FLAG, 0x20000000).
    pub error_frame: bool,
    /// `R`/`T` from `candump -x`, when present.
    pub direction: Option<Direction>,
}

/// Direction annotation written by `candump -x`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Received (`R`).
    Rx,
    /// Sent by this host (`T`).
    Tx,
}

/// A log line that could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LogError {
    /// The line is not a candump log line.
    #[error("line {line}: {reason}")]
    Malformed {
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        reason: String,
    },
    /// The last line is malformed: the log was cut short while being written. Every line
    /// before it was read.
    #[error("line {line}: {reason} (the last line, cut short)")]
    Truncated {
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        reason: String,
    },
    /// Reading failed.
    #[error("line {line}: read error: {reason}")]
    Io {
        /// 1-based number of the line being read.
        line: u64,
        /// The operating system's reason.
        reason: String,
    },
}

impl LogError {
    /// The 1-based line number.
    pub fn line(&self) -> u64 {
        match self {
            LogError::Malformed { line, .. }
            | LogError::Truncated { line, .. }
            | LogError::Io { line, .. } => *line,
        }
    }

    /// What is wrong, without the line number.
    pub fn reason(&self) -> &str {
        match self {
            LogError::Malformed { reason, .. }
            | LogError::Truncated { reason, .. }
            | LogError::Io { reason, .. } => reason,
        }
    }
}

/// Streaming reader: an iterator of records, one line at a time. After a malformed line the
/// iterator goes on with the next line; after a read error or a [`LogError::Truncated`] last
/// line it ends.
pub struct LogReader<R> {
    input: R,
    buf: Vec<u8>,
    line: u64,
    dropcount_lines: u64,
    done: bool,
}

impl<R: BufRead> LogReader<R> {
    /// Reads from `input`.
    pub fn new(input: R) -> Self {
        LogReader {
            input,
            buf: Vec::with_capacity(256),
            line: 0,
            dropcount_lines: 0,
            done: false,
        }
    }

    /// Number of the last line read (1-based).
    pub fn line_number(&self) -> u64 {
        self.line
    }

    /// `DROPCOUNT:` notices skipped so far.
    pub fn dropcount_lines(&self) -> u64 {
        self.dropcount_lines
    }
}

impl<R: BufRead> Iterator for LogReader<R> {
    type Item = Result<LogRecord, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            self.buf.clear();
            match self.input.read_until(b'\n', &mut self.buf) {
                Ok(0) => {
                    self.done = true;
                    return None;
                }
                Ok(_) => {}
                Err(e) => {
                    self.done = true;
                    return Some(Err(LogError::Io {
                        line: self.line + 1,
                        reason: e.to_string(),
                    }));
                }
            }
            self.line += 1;
            match parse_line(&self.buf) {
                Ok(Line::Record(r)) => return Some(Ok(r)),
                Ok(Line::Blank) => {}
                Ok(Line::DropCount) => self.dropcount_lines += 1,
                Err(reason) => {
                    let line = self.line;
                    // Nothing after it: the log ends in this line (a read error here is met
                    // again, and reported, on the next call).
                    if self.input.fill_buf().is_ok_and(|rest| rest.is_empty()) {
                        self.done = true;
                        return Some(Err(LogError::Truncated { line, reason }));
                    }
                    return Some(Err(LogError::Malformed { line, reason }));
                }
            }
        }
        None
    }
}

/// What one line held.
#[derive(Debug, PartialEq, Eq)]
pub enum Line {
    /// A frame.
    Record(LogRecord),
    /// Empty or whitespace only.
    Blank,
    /// candump's `DROPCOUNT:` notice.
    DropCount,
}

const CAN_ERR_FLAG: u32 = 0x2000_0000;
const FD_BRS: u8 = 0x1;
const FD_ESI: u8 = 0x2;
const FD_FDF: u8 = 0x4;

/// Parses one log line (with or without its line ending).
pub fn parse_line(raw: &[u8]) -> Result<Line, String> {
    let mut s = raw;
    while let [rest @ .., b'\n' | b'\r'] = s {
        s = rest;
    }
    if s.iter().all(u8::is_ascii_whitespace) {
        return Ok(Line::Blank);
    }
    if s.starts_with(b"DROPCOUNT:") {
        return Ok(Line::DropCount);
    }
    let mut fields = s
        .split(|b| *b == b' ' || *b == b'\t')
        .filter(|f| !f.is_empty());
    let ts = fields.next().ok_or("empty line")?;
    let t_ns = parse_timestamp(ts)?;
    let iface = fields
        .next()
        .ok_or("missing interface name after the timestamp")?;
    let iface = std::str::from_utf8(iface)
        .map_err(|_| "interface name is not UTF-8 text".to_string())?
        .to_string();
    let token = fields
        .next()
        .ok_or("missing frame after the interface name")?;
    let (frame, error_frame) = parse_frame(token)?;
    let direction = match fields.next() {
        None => None,
        Some(b"R") => Some(Direction::Rx),
        Some(b"T") => Some(Direction::Tx),
        Some(other) => {
            return Err(format!(
                "unexpected `{}` after the frame (only R or T may follow)",
                show(other)
            ))
        }
    };
    if let Some(extra) = fields.next() {
        return Err(format!(
            "unexpected `{}` at the end of the line",
            show(extra)
        ));
    }
    Ok(Line::Record(LogRecord {
        t_ns,
        iface,
        frame,
        error_frame,
        direction,
    }))
}

fn show(b: &[u8]) -> String {
    let s = String::from_utf8_lossy(b);
    if s.chars().count() > 40 {
        format!("{}...", s.chars().take(40).collect::<String>())
    } else {
        s.into_owned()
    }
}

fn parse_timestamp(ts: &[u8]) -> Result<u64, String> {
    let bad = |why: &str| format!("bad timestamp `{}`: {why}", show(ts));
    let inner = ts
        .strip_prefix(b"(")
        .and_then(|t| t.strip_suffix(b")"))
        .ok_or_else(|| bad("expected (seconds.fraction)"))?;
    let dot = inner
        .iter()
        .position(|b| *b == b'.')
        .ok_or_else(|| bad("no '.' between seconds and fraction"))?;
    let (secs, frac) = (&inner[..dot], &inner[dot + 1..]);
    if secs.is_empty()
        || !secs.iter().all(u8::is_ascii_digit)
        || !frac.iter().all(u8::is_ascii_digit)
    {
        return Err(bad("seconds and fraction must be decimal digits"));
    }
    let scale = match frac.len() {
        6 => 1_000,
        9 => 1,
        _ => return Err(bad("needs 6 or 9 fractional digits")),
    };
    let secs = decimal(secs).ok_or_else(|| bad("seconds too large"))?;
    let frac = decimal(frac).ok_or_else(|| bad("fraction too large"))?;
    secs.checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(frac * scale))
        .ok_or_else(|| bad("time too large for u64 nanoseconds"))
}

fn decimal(d: &[u8]) -> Option<u64> {
    d.iter().try_fold(0u64, |acc, b| {
        acc.checked_mul(10)?.checked_add(u64::from(b - b'0'))
    })
}

fn nibble(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

fn hex_u32(d: &[u8]) -> Option<u32> {
    d.iter()
        .try_fold(0u32, |acc, &b| Some((acc << 4) | u32::from(nibble(b)?)))
}

/// Data bytes `AABBCC` or `AA.BB.CC`; returns the count and an optional `_X` raw DLC suffix.
fn parse_data(d: &[u8], buf: &mut [u8; 64], max: usize) -> Result<(usize, Option<u8>), String> {
    let mut n = 0;
    let mut i = 0;
    while i < d.len() {
        match d[i] {
            b'.' => i += 1,
            b'_' => {
                let dlc = match &d[i + 1..] {
                    [x] => nibble(*x).filter(|v| (9..=15).contains(v)),
                    _ => None,
                };
                return match dlc {
                    Some(v) if n == 8 && max == 8 => Ok((n, Some(v))),
                    _ => Err(format!(
                        "bad raw DLC suffix `{}`: only an 8-byte classic frame may end in _9.._F",
                        show(&d[i..])
                    )),
                };
            }
            _ => {
                let (Some(hi), Some(lo)) = (nibble(d[i]), d.get(i + 1).copied().and_then(nibble))
                else {
                    return Err(format!(
                        "bad data `{}`: expected pairs of hex digits",
                        show(d)
                    ));
                };
                if n == max {
                    return Err(format!("more than {max} data bytes"));
                }
                buf[n] = (hi << 4) | lo;
                n += 1;
                i += 2;
            }
        }
    }
    Ok((n, None))
}

fn parse_frame(token: &[u8]) -> Result<(Frame, bool), String> {
    let bad = |why: String| format!("bad frame `{}`: {why}", show(token));
    let hash = token
        .iter()
        .position(|b| *b == b'#')
        .ok_or_else(|| bad("no '#' after the identifier".into()))?;
    let (id_hex, rest) = (&token[..hash], &token[hash + 1..]);
    let raw_id = hex_u32(id_hex).ok_or_else(|| bad("identifier is not hex".into()))?;
    let (id, extended, error_frame) = match id_hex.len() {
        3 => {
            if raw_id > 0x7FF {
                return Err(bad(format!(
                    "standard identifier {raw_id:#x} exceeds 0x7FF"
                )));
            }
            (raw_id, false, false)
        }
        8 => {
            if raw_id & !(0x1FFF_FFFF | CAN_ERR_FLAG) != 0 {
                return Err(bad(format!(
                    "identifier {raw_id:#x} has bits above 29 set (other than the error flag)"
                )));
            }
            (raw_id & 0x1FFF_FFFF, true, raw_id & CAN_ERR_FLAG != 0)
        }
        5 => return Err(bad("CAN XL frames are not supported".into())),
        n => {
            return Err(bad(format!(
                "identifier has {n} hex digits; 3 (standard) or 8 (extended) expected"
            )))
        }
    };
    let mut buf = [0u8; 64];
    let frame = match rest.first() {
        Some(b'R' | b'r') => {
            let dlc = match &rest[1..] {
                [] => 0,
                [d] => nibble(*d)
                    .filter(|v| *v <= 8)
                    .ok_or_else(|| bad("remote DLC must be 0..8".into()))?,
                [b'8', b'_', x] if nibble(*x).is_some_and(|v| v >= 9) => 8,
                _ => return Err(bad("remote frame is R or R<dlc>".into())),
            };
            Frame::remote(id, extended, dlc)
        }
        Some(b'#') => {
            let flags = rest
                .get(1)
                .copied()
                .and_then(nibble)
                .ok_or_else(|| bad("CAN FD frame needs a flags hex digit after ##".into()))?;
            let (n, _) = parse_data(&rest[2..], &mut buf, 64).map_err(bad)?;
            Frame::fd(
                id,
                extended,
                &buf[..n],
                flags & FD_BRS != 0,
                flags & FD_ESI != 0,
            )
        }
        _ => {
            let (n, _) = parse_data(rest, &mut buf, 8).map_err(bad)?;
            Frame::new(id, extended, &buf[..n])
        }
    }
    .map_err(|e| bad(e.to_string()))?;
    if error_frame && frame.kind() != FrameKind::Data {
        return Err(bad("an error frame is neither remote nor FD".into()));
    }
    Ok((frame, error_frame))
}

/// Fractional digits the writer prints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimestampPrecision {
    /// 6 digits, as `candump -l` writes; sub-microsecond parts are truncated.
    Micros,
    /// 9 digits.
    Nanos,
}

/// Writes candump log lines.
pub struct LogWriter<W> {
    out: W,
    precision: TimestampPrecision,
}

impl<W: Write> LogWriter<W> {
    /// A writer with microsecond timestamps.
    pub fn new(out: W) -> Self {
        Self::with_precision(out, TimestampPrecision::Micros)
    }

    /// A writer with the given timestamp precision.
    pub fn with_precision(out: W, precision: TimestampPrecision) -> Self {
        LogWriter { out, precision }
    }

    /// Writes one record.
    pub fn write(&mut self, rec: &LogRecord) -> io::Result<()> {
        let mut line = [0u8; 256];
        let n = format_record(rec, self.precision, &mut line)?;
        self.out.write_all(&line[..n])
    }

    /// Writes a data frame received on `iface` at `t_ns`.
    pub fn write_frame(&mut self, t_ns: u64, iface: &str, frame: &Frame) -> io::Result<()> {
        let mut line = [0u8; 256];
        let n = format_parts(t_ns, iface, frame, false, None, self.precision, &mut line)?;
        self.out.write_all(&line[..n])
    }

    /// Flushes the output.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// The underlying output.
    pub fn into_inner(self) -> W {
        self.out
    }
}

/// Formats one record as a log line (with `\n`) into `buf`, returning its length.
pub fn format_record(
    rec: &LogRecord,
    precision: TimestampPrecision,
    buf: &mut [u8; 256],
) -> io::Result<usize> {
    format_parts(
        rec.t_ns,
        &rec.iface,
        &rec.frame,
        rec.error_frame,
        rec.direction,
        precision,
        buf,
    )
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

fn format_parts(
    t_ns: u64,
    iface: &str,
    frame: &Frame,
    error_frame: bool,
    direction: Option<Direction>,
    precision: TimestampPrecision,
    buf: &mut [u8; 256],
) -> io::Result<usize> {
    if iface.is_empty() || iface.len() > 64 || iface.bytes().any(|b| b.is_ascii_whitespace()) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("interface name `{iface}` must be 1..64 bytes without spaces"),
        ));
    }
    let mut w = Cursor { buf, n: 0 };
    let secs = t_ns / 1_000_000_000;
    let ns = t_ns % 1_000_000_000;
    w.put(b"(");
    w.dec(secs, 10);
    w.put(b".");
    match precision {
        TimestampPrecision::Micros => w.dec(ns / 1_000, 6),
        TimestampPrecision::Nanos => w.dec(ns, 9),
    }
    w.put(b") ");
    w.put(iface.as_bytes());
    w.put(b" ");
    if error_frame {
        w.hex(frame.id() | CAN_ERR_FLAG, 8);
    } else if frame.is_extended() {
        w.hex(frame.id(), 8);
    } else {
        w.hex(frame.id(), 3);
    }
    w.put(b"#");
    match frame.kind() {
        FrameKind::Remote => {
            w.put(b"R");
            if !frame.is_empty() {
                w.hex(frame.len() as u32, 1);
            }
        }
        FrameKind::Fd { brs, esi } => {
            let flags = FD_FDF | if brs { FD_BRS } else { 0 } | if esi { FD_ESI } else { 0 };
            w.put(b"#");
            w.hex(u32::from(flags), 1);
        }
        FrameKind::Data => {}
    }
    for &b in frame.data() {
        w.hex(u32::from(b), 2);
    }
    match direction {
        Some(Direction::Rx) => w.put(b" R"),
        Some(Direction::Tx) => w.put(b" T"),
        None => {}
    }
    w.put(b"\n");
    Ok(w.n)
}

/// A line being built in a stack buffer (the longest line is well under 256 bytes:
/// 23 + 64 + 1 + 11 + 128 + 3).
struct Cursor<'a> {
    buf: &'a mut [u8; 256],
    n: usize,
}

impl Cursor<'_> {
    fn put(&mut self, b: &[u8]) {
        self.buf[self.n..self.n + b.len()].copy_from_slice(b);
        self.n += b.len();
    }
    fn dec(&mut self, mut v: u64, min_digits: usize) {
        let mut tmp = [0u8; 20];
        let mut i = tmp.len();
        while v > 0 || tmp.len() - i < min_digits {
            i -= 1;
            tmp[i] = b'0' + (v % 10) as u8;
            v /= 10;
        }
        self.put(&tmp[i..]);
    }
    fn hex(&mut self, v: u32, digits: usize) {
        for k in (0..digits).rev() {
            self.buf[self.n] = HEX[((v >> (4 * k)) & 0xF) as usize];
            self.n += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::frame::FD_LENGTHS;

    fn rec(line: &str) -> LogRecord {
        match parse_line(line.as_bytes()) {
            Ok(Line::Record(r)) => r,
            other => panic!("{line}: {other:?}"),
        }
    }

    fn write(r: &LogRecord, p: TimestampPrecision) -> String {
        let mut b = [0u8; 256];
        let n = format_record(r, p, &mut b).expect("format");
        String::from_utf8(b[..n].to_vec()).expect("ascii")
    }

    #[test]
    fn reads_the_documented_forms() {
        let r = rec("(1436509052.249713) vcan0 123#DEADBEEF");
        assert_eq!(r.t_ns, 1_436_509_052_249_713_000);
        assert_eq!(r.iface, "vcan0");
        assert_eq!(
            r.frame,
            Frame::standard(0x123, &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap()
        );
        assert!(!r.error_frame);

        let r = rec("(0.000000001) can1 12345678#00.11.22");
        let r9 = rec("(0.000000001) can1 12345678#001122");
        assert_eq!(r.t_ns, 1);
        assert_eq!(
            r.frame,
            Frame::new(0x1234_5678, true, &[0, 0x11, 0x22]).unwrap()
        );
        assert_eq!(r.frame, r9.frame);

        assert_eq!(
            rec("(1.000000) c 123#R").frame,
            Frame::remote(0x123, false, 0).unwrap()
        );
        assert_eq!(
            rec("(1.000000) c 123#r5").frame,
            Frame::remote(0x123, false, 5).unwrap()
        );
        assert_eq!(
            rec("(1.000000) c 123#").frame,
            Frame::standard(0x123, &[]).unwrap()
        );

        let r = rec("(1.000000) c 123##3112233");
        assert_eq!(
            r.frame,
            Frame::fd(0x123, false, &[0x11, 0x22, 0x33], true, true).unwrap()
        );
        let r = rec("(1.000000) c 00000123##4");
        assert_eq!(r.frame, Frame::fd(0x123, true, &[], false, false).unwrap());

        let r = rec("(1.000000) c 20000080#0000000000000000");
        assert!(r.error_frame);
        assert_eq!(r.frame.id(), 0x80);

        let r = rec("(1.000000)   can0 123#11 T");
        assert_eq!(r.direction, Some(Direction::Tx));
        let r = rec("(1.000000) c 123#1122334455667788_C\r\n");
        assert_eq!(r.frame.len(), 8);
    }

    #[test]
    fn malformed_lines_say_what_is_wrong() {
        let cases = [
            ("1.000000 c 123#11", "expected (seconds.fraction)"),
            ("(1.0000) c 123#11", "6 or 9 fractional"),
            ("(1.000000) c", "missing frame"),
            ("(1.000000) c 1234#11", "3 (standard) or 8 (extended)"),
            ("(1.000000) c 800#11", "exceeds 0x7FF"),
            ("(1.000000) c 123#1", "pairs of hex digits"),
            ("(1.000000) c 123#GG", "pairs of hex digits"),
            (
                "(1.000000) c 123#112233445566778899",
                "more than 8 data bytes",
            ),
            ("(1.000000) c 123##1112233445566778899", "payload length 9"),
            ("(1.000000) c 123#R9", "remote DLC"),
            ("(1.000000) c 123 11", "no '#'"),
            ("(1.000000) c 123#11 X", "only R or T"),
            ("(1.000000) c 12345#11", "CAN XL"),
            ("(1.000000) c 40000123#11", "bits above 29"),
            ("(1.000000) c 123#11_9", "raw DLC"),
        ];
        for (line, want) in cases {
            let e = parse_line(line.as_bytes()).expect_err(line);
            assert!(e.contains(want), "{line}: {e}");
        }
    }

    #[test]
    fn reader_names_line_numbers_and_continues() {
        let log = "(1.000000) c 123#11\n\nDROPCOUNT: dropped 1 CAN frame on 'c' socket (total drops 1)\n(2.000000) c 12#11\n(3.000000) c 123#22\n";
        let mut r = LogReader::new(log.as_bytes());
        assert!(r.next().unwrap().is_ok());
        let e = r.next().unwrap().unwrap_err();
        assert_eq!(e.line(), 4);
        assert!(
            e.to_string().starts_with("line 4: bad frame `12#11`"),
            "{e}"
        );
        assert_eq!(r.next().unwrap().unwrap().t_ns, 3_000_000_000);
        assert!(r.next().is_none());
        assert_eq!(r.dropcount_lines(), 1);
    }

    #[test]
    fn a_malformed_last_line_is_a_truncation_and_ends_the_log() {
        let good = "(1.000000) c 123#11\n(2.000000) c 12#11\n(3.000000) c 123#22\n";
        for cut in [
            "(4.00",
            "(4.000000) c 123#2",
            "\0\0\0\0",
            "(4.000000) c 1\n",
        ] {
            let log = format!("{good}{cut}");
            let got: Vec<_> = LogReader::new(log.as_bytes()).collect();
            assert_eq!(got.len(), 4, "{cut:?}: {got:?}");
            assert!(got[0].is_ok() && got[2].is_ok(), "{cut:?}");
            // The malformed line 2 is followed by more: an error, and reading goes on.
            assert!(matches!(got[1], Err(LogError::Malformed { line: 2, .. })));
            match &got[3] {
                Err(e @ LogError::Truncated { line: 4, .. }) => {
                    assert!(e.to_string().contains("cut short"), "{e}");
                    assert!(!e.reason().contains("line"), "{e}");
                }
                other => panic!("{cut:?}: {other:?}"),
            }
        }
        // A good last line without its newline is a record, not a truncation.
        let got: Vec<_> = LogReader::new("(1.000000) c 123#11".as_bytes()).collect();
        assert!(matches!(got[..], [Ok(_)]), "{got:?}");
    }

    #[test]
    fn writer_matches_candump_and_round_trips() {
        let lines = [
            "(1436509052.249713) vcan0 123#DEADBEEF\n",
            "(0000000001.000000) can0 1FFFFFFF#\n",
            "(0000000001.000000) can0 00000001#R8\n",
            "(0000000001.000000) can0 7FF#R\n",
            "(0000000001.000000) can0 123##5000102030405060708090A0B\n",
            "(0000000001.000000) can0 123##6\n",
            "(0000000001.000000) can0 20000004#0004000000000000\n",
            "(0000000001.000000) my-bus.2 123#00 R\n",
        ];
        for l in lines {
            let r = rec(l);
            let w = write(&r, TimestampPrecision::Micros);
            let r2 = rec(&w);
            assert_eq!(r, r2, "{l}");
            assert_eq!(write(&r2, TimestampPrecision::Micros), w);
        }
        // Exact bytes for inputs already in canonical form.
        for l in &lines[1..] {
            assert_eq!(write(&rec(l), TimestampPrecision::Micros), *l);
        }
        let r = rec("(12.123456789) c 123#01");
        assert_eq!(
            write(&r, TimestampPrecision::Nanos),
            "(0000000012.123456789) c 123#01\n"
        );
        assert_eq!(
            write(&r, TimestampPrecision::Micros),
            "(0000000012.123456) c 123#01\n"
        );
    }

    #[test]
    fn writer_refuses_bad_interface_names() {
        let mut r = rec("(1.000000) c 123#01");
        r.iface = "a b".into();
        let mut b = [0u8; 256];
        assert!(format_record(&r, TimestampPrecision::Micros, &mut b).is_err());
    }

    proptest::proptest! {
        #[test]
        fn any_record_round_trips_byte_identically(
            t_ns in 0u64..4_000_000_000_000_000_000,
            nanos in proptest::bool::ANY,
            kind in 0u8..4,
            extended in proptest::bool::ANY,
            id in 0u32..0x2000_0000,
            data in proptest::collection::vec(proptest::num::u8::ANY, 0..=64),
            flags in 0u8..4,
            iface in "[a-z][a-z0-9_.-]{0,14}",
        ) {
            let id = if extended { id } else { id & 0x7FF };
            let (frame, error_frame) = match kind {
                0 => (Frame::new(id, extended, &data[..data.len().min(8)]).unwrap(), false),
                1 => (Frame::remote(id, extended, (data.len() % 9) as u8).unwrap(), false),
                2 => {
                    let n = *FD_LENGTHS.iter().rev().find(|&&n| n <= data.len()).unwrap();
                    (Frame::fd(id, extended, &data[..n], flags & 1 != 0, flags & 2 != 0).unwrap(), false)
                }
                _ => (Frame::new(id, true, &data[..data.len().min(8)]).unwrap(), true),
            };
            let p = if nanos { TimestampPrecision::Nanos } else { TimestampPrecision::Micros };
            let t_ns = if nanos { t_ns } else { t_ns / 1000 * 1000 };
            let r = LogRecord { t_ns, iface, frame, error_frame, direction: None };
            let text = write(&r, p);
            let back = rec(&text);
            proptest::prop_assert_eq!(&back, &r);
            proptest::prop_assert_eq!(write(&back, p), text);
        }
    }
}
