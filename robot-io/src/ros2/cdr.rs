//! OMG CDR as ROS 2 puts it on the wire (XCDR1, "plain" CDR, little-endian):
//! a 4-byte encapsulation header `00 01 00 00` (CDR_LE, no options), then
//! the fields in declaration order, each primitive aligned to its own size
//! (1, 2, 4 or 8 bytes) counted from the byte after the header; strings as a
//! u32 length that counts the terminating NUL, the bytes and the NUL;
//! sequences as a u32 element count and the elements; fixed arrays as the
//! elements alone. Nested messages add no framing of their own.
//!
//! The reader never trusts a length: every count is checked against the
//! bytes that remain before anything is allocated, so a hostile or
//! truncated message is an error naming the offset, never a panic or a
//! huge allocation.

/// The encapsulation header of little-endian plain CDR (CDR_LE).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why a CDR message could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    #[error("CDR: {needed} bytes needed at offset {offset} for {what}, {left} left")]
    Truncated { what: &'static str, offset: usize, needed: usize, left: usize },
    #[error("CDR: encapsulation {found:02x?} is not little-endian plain CDR (00 01 00 00)")]
    Encapsulation { found: [u8; 4] },
    #[error("CDR: string at offset {offset}: {what}")]
    BadString { offset: usize, what: &'static str },
    #[error("CDR: {what} at offset {offset}: {count} elements of {elem_bytes} bytes exceed the {left} bytes left")]
    BadLength { what: &'static str, offset: usize, count: u32, elem_bytes: usize, left: usize },
    #[error("CDR: {what}: {detail}")]
    BadValue { what: &'static str, detail: String },
}

/// Writes one CDR message: the header first, then fields with alignment.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    pub fn with_capacity(bytes: usize) -> Self {
        let mut buf = Vec::with_capacity(bytes + 4);
        buf.extend_from_slice(&CDR_LE_HEADER);
        Self { buf }
    }

    /// Pads with zeros so the next field starts at a multiple of `n`
    /// counted from the end of the encapsulation header.
    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }
    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A string: u32 length with the NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// A sequence's element count (the elements follow).
    pub fn seq_len(&mut self, n: usize) {
        self.u32(n as u32);
    }
    /// A `uint8[]` / `byte[]` sequence: count and the bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        self.seq_len(b.len());
        self.buf.extend_from_slice(b);
    }

    /// The message, header included.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one CDR message, checking every length against what is left.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header (little-endian plain CDR only).
    pub fn new(message: &'a [u8]) -> Result<Self, CdrError> {
        let Some(head) = message.get(..4) else {
            return Err(CdrError::Truncated { what: "the encapsulation header", offset: 0, needed: 4, left: message.len() });
        };
        let found: [u8; 4] = [head[0], head[1], head[2], head[3]];
        // the options bytes (2..4) carry padding hints only; the kind must be CDR_LE
        if found[..2] != CDR_LE_HEADER[..2] {
            return Err(CdrError::Encapsulation { found });
        }
        Ok(Self { body: &message[4..], pos: 0 })
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.body.len() - self.pos
    }

    /// Offset in the whole message (header included), for error messages.
    fn offset(&self) -> usize {
        self.pos + 4
    }

    fn align(&mut self, n: usize, what: &'static str) -> Result<(), CdrError> {
        let pad = (n - self.pos % n) % n;
        if pad > self.remaining() {
            return Err(CdrError::Truncated { what, offset: self.offset(), needed: pad, left: self.remaining() });
        }
        self.pos += pad;
        Ok(())
    }

    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CdrError> {
        if n > self.remaining() {
            return Err(CdrError::Truncated { what, offset: self.offset(), needed: n, left: self.remaining() });
        }
        let s = &self.body[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        self.align(N, what)?;
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    pub fn u8(&mut self, what: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(1, what)?[0])
    }
    pub fn bool(&mut self, what: &'static str) -> Result<bool, CdrError> {
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(CdrError::BadValue { what, detail: format!("boolean byte {v} is neither 0 nor 1") }),
        }
    }
    pub fn u16(&mut self, what: &'static str) -> Result<u16, CdrError> {
        Ok(u16::from_le_bytes(self.array::<2>(what)?))
    }
    pub fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.array::<4>(what)?))
    }
    pub fn i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.array::<4>(what)?))
    }
    pub fn f32(&mut self, what: &'static str) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.array::<4>(what)?))
    }
    pub fn f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.array::<8>(what)?))
    }

    /// A string: its length must count a terminating NUL that is there, and
    /// the bytes before it must be UTF-8.
    pub fn string(&mut self, what: &'static str) -> Result<String, CdrError> {
        let at = self.offset();
        let n = self.u32(what)? as usize;
        if n == 0 {
            return Err(CdrError::BadString { offset: at, what: "length 0 (a CDR string counts its NUL)" });
        }
        let bytes = self.take(n, what)?;
        let (text, nul) = bytes.split_at(n - 1);
        if nul != [0] {
            return Err(CdrError::BadString { offset: at, what: "no terminating NUL" });
        }
        String::from_utf8(text.to_vec()).map_err(|_| CdrError::BadString { offset: at, what: "not UTF-8" })
    }

    /// A sequence's element count, checked against the bytes left given the
    /// smallest size an element can have (so a count cannot ask for more
    /// memory than the message could fill).
    pub fn seq_len(&mut self, what: &'static str, min_elem_bytes: usize) -> Result<usize, CdrError> {
        let at = self.offset();
        let count = self.u32(what)?;
        let left = self.remaining();
        if (count as u64).saturating_mul(min_elem_bytes.max(1) as u64) > left as u64 {
            return Err(CdrError::BadLength { what, offset: at, count, elem_bytes: min_elem_bytes.max(1), left });
        }
        Ok(count as usize)
    }

    /// A `uint8[]` sequence.
    pub fn bytes(&mut self, what: &'static str) -> Result<Vec<u8>, CdrError> {
        let n = self.seq_len(what, 1)?;
        Ok(self.take(n, what)?.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_aligned_from_the_end_of_the_header() {
        // u8 at 0, u32 padded to 4, u16 at 8, f64 padded to 16; string at 24.
        let mut w = CdrWriter::new();
        w.u8(0xAB);
        w.u32(0x0102_0304);
        w.u16(0x0506);
        w.f64(1.0);
        w.string("hi");
        let b = w.finish();
        #[rustfmt::skip]
        let want: Vec<u8> = vec![
            0x00, 0x01, 0x00, 0x00,                         // CDR_LE
            0xAB, 0, 0, 0,                                  // u8 + 3 pad
            0x04, 0x03, 0x02, 0x01,                         // u32
            0x06, 0x05, 0, 0, 0, 0, 0, 0,                   // u16 + 6 pad
            0, 0, 0, 0, 0, 0, 0xF0, 0x3F,                   // 1.0f64
            3, 0, 0, 0, b'h', b'i', 0,                      // "hi" with its NUL
        ];
        assert_eq!(b, want);
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u8("a").unwrap(), 0xAB);
        assert_eq!(r.u32("b").unwrap(), 0x0102_0304);
        assert_eq!(r.u16("c").unwrap(), 0x0506);
        assert_eq!(r.f64("d").unwrap(), 1.0);
        assert_eq!(r.string("e").unwrap(), "hi");
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn an_empty_string_is_a_length_of_one_and_a_nul() {
        let mut w = CdrWriter::new();
        w.string("");
        w.bytes(&[7, 8]);
        assert_eq!(w.finish(), vec![0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 7, 8]);
    }

    #[test]
    fn hostile_lengths_and_truncations_are_errors_naming_the_offset() {
        assert!(matches!(CdrReader::new(&[0, 1]), Err(CdrError::Truncated { .. })));
        assert_eq!(CdrReader::new(&[0, 0, 0, 0]).unwrap_err(), CdrError::Encapsulation { found: [0, 0, 0, 0] });
        // a sequence claiming 4 billion elements in a 12-byte message
        let b = [0, 1, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 1, 2, 3, 4];
        let e = CdrReader::new(&b).unwrap().bytes("data").unwrap_err();
        assert_eq!(e, CdrError::BadLength { what: "data", offset: 4, count: u32::MAX, elem_bytes: 1, left: 4 });
        assert!(e.to_string().contains("offset 4"), "{e}");
        // a string whose length runs past the end, one without its NUL, one of length 0
        assert!(matches!(CdrReader::new(&[0, 1, 0, 0, 9, 0, 0, 0, b'a']).unwrap().string("s"), Err(CdrError::Truncated { .. })));
        assert!(matches!(CdrReader::new(&[0, 1, 0, 0, 2, 0, 0, 0, b'a', b'b']).unwrap().string("s"), Err(CdrError::BadString { .. })));
        assert!(matches!(CdrReader::new(&[0, 1, 0, 0, 0, 0, 0, 0]).unwrap().string("s"), Err(CdrError::BadString { .. })));
        // a boolean that is neither 0 nor 1
        assert!(matches!(CdrReader::new(&[0, 1, 0, 0, 2]).unwrap().bool("b"), Err(CdrError::BadValue { .. })));
        // a f64 cut short after its padding
        let mut r = CdrReader::new(&[0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 2]).unwrap();
        r.u8("x").unwrap();
        assert_eq!(r.f64("y").unwrap_err(), CdrError::Truncated { what: "y", offset: 12, needed: 8, left: 2 });
    }
}
