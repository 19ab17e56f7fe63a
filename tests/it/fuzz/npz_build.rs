//! Hand-made `.npz` archives for the zip-bomb cases (issue 25): a raw deflate stream that
//! inflates to any number of zero bytes at 13 bits per 258 of them, and a zip container
//! whose every field (declared sizes, CRC, zip64) the caller chooses, lies included. The
//! `zip` crate's writer computes honest fields, so it cannot make these.
//!
//! Included as a module by `fuzz/zip.rs` and `reliability/files.rs`.
#![allow(dead_code)]

/// A `.npy` (version 1) header for `descr` and `shape` (the text inside the parentheses),
/// padded to a multiple of 64 bytes as NumPy writes it.
pub fn npy_header(descr: &str, shape: &str) -> Vec<u8> {
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({shape}), }}");
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((h.len() as u16).to_le_bytes());
    b.extend(h.as_bytes());
    b
}

/// Bits in deflate's order (least significant first).
struct Bits {
    out: Vec<u8>,
    acc: u64,
    n: u32,
}

impl Bits {
    fn put(&mut self, value: u64, n: u32) {
        self.acc |= value << self.n;
        self.n += n;
        while self.n >= 8 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n -= 8;
        }
    }

    /// A Huffman code of `len` bits (written most significant bit first).
    fn code(&mut self, code: u32, len: u32) {
        self.put((code.reverse_bits() >> (32 - len)) as u64, len);
    }

    fn literal(&mut self, b: u8) {
        // The fixed code (RFC 1951, 3.2.6): 0-143 in 8 bits from 0x30, 144-255 in 9 from 0x190.
        if b < 144 {
            self.code(0x30 + b as u32, 8);
        } else {
            self.code(0x190 + (b as u32 - 144), 9);
        }
    }
}

/// A raw deflate stream (one fixed-Huffman block) of `prefix` and then `zeros` zero bytes:
/// one literal zero, then copies of length 258 at distance 1 (symbol 285, 8 bits, and
/// distance code 0, 5 bits), the rest as literals. About `zeros / 160` bytes.
pub fn deflate_zeros(prefix: &[u8], zeros: u64) -> Vec<u8> {
    let mut w = Bits {
        out: Vec::with_capacity((zeros / 150) as usize + prefix.len() + 16),
        acc: 0,
        n: 0,
    };
    w.put(1, 1); // BFINAL
    w.put(1, 2); // BTYPE = 01, fixed Huffman codes
    for &b in prefix {
        w.literal(b);
    }
    let mut left = zeros;
    if left > 0 {
        w.literal(0);
        left -= 1;
    }
    // Symbol 285 (0xC5 in 8 bits) and distance code 0 (5 zero bits) as one 13-bit group.
    let copy = (0xC5u32.reverse_bits() >> 24) as u64;
    while left >= 258 {
        w.put(copy, 13);
        left -= 258;
    }
    for _ in 0..left {
        w.literal(0);
    }
    w.code(0, 7); // end of block (256)
    if w.n > 0 {
        w.out.push(w.acc as u8);
    }
    w.out
}

/// CRC-32 (IEEE), bit by bit: for the small honest entries only.
pub fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// One archive entry, every header field as given.
pub struct Entry {
    pub name: String,
    /// 0 = stored, 8 = deflated.
    pub method: u16,
    /// The bytes as they lie in the archive (compressed for method 8).
    pub data: Vec<u8>,
    pub crc: u32,
    /// The uncompressed size the headers declare (true or not).
    pub declared_size: u64,
    /// The compressed size the headers declare (normally `data.len()`).
    pub declared_compressed: u64,
    /// Declare the sizes in a zip64 extra field (needed past 4 GiB).
    pub zip64: bool,
}

impl Entry {
    /// A deflated `.npy` entry of `header` and `zeros` zero bytes, with honest sizes and,
    /// where it is cheap to compute (up to 1 MiB), an honest CRC (else 0: a reader that
    /// inflates the whole entry finds it wrong, one that stops early never checks it).
    pub fn zeros(name: &str, header: &[u8], zeros: u64) -> Self {
        let data = deflate_zeros(header, zeros);
        let total = header.len() as u64 + zeros;
        let crc = if total <= 1 << 20 {
            let mut all = header.to_vec();
            all.resize(total as usize, 0);
            crc32(&all)
        } else {
            0
        };
        Entry {
            name: name.into(),
            method: 8,
            declared_compressed: data.len() as u64,
            data,
            crc,
            declared_size: total,
            zip64: false,
        }
    }
}

fn u16le(b: &mut Vec<u8>, v: u16) {
    b.extend(v.to_le_bytes());
}

fn u32le(b: &mut Vec<u8>, v: u32) {
    b.extend(v.to_le_bytes());
}

/// A zip archive of `entries` (local headers, data, central directory, end record).
pub fn zip(entries: &[Entry]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    for e in entries {
        let offset = out.len() as u32;
        let (csize, usize_, extra) = if e.zip64 {
            let mut x = Vec::new();
            u16le(&mut x, 0x0001);
            u16le(&mut x, 16);
            x.extend(e.declared_size.to_le_bytes());
            x.extend(e.declared_compressed.to_le_bytes());
            (u32::MAX, u32::MAX, x)
        } else {
            (
                e.declared_compressed as u32,
                e.declared_size as u32,
                Vec::new(),
            )
        };
        let version = if e.zip64 { 45 } else { 20 };
        // Local file header.
        u32le(&mut out, 0x0403_4b50);
        u16le(&mut out, version);
        u16le(&mut out, 0); // flags
        u16le(&mut out, e.method);
        u16le(&mut out, 0); // time
        u16le(&mut out, 0x21); // date: 1980-01-01
        u32le(&mut out, e.crc);
        u32le(&mut out, csize);
        u32le(&mut out, usize_);
        u16le(&mut out, e.name.len() as u16);
        u16le(&mut out, extra.len() as u16);
        out.extend(e.name.as_bytes());
        out.extend(&extra);
        out.extend(&e.data);
        // Its central directory header.
        u32le(&mut central, 0x0201_4b50);
        u16le(&mut central, version); // made by
        u16le(&mut central, version); // needed
        u16le(&mut central, 0);
        u16le(&mut central, e.method);
        u16le(&mut central, 0);
        u16le(&mut central, 0x21);
        u32le(&mut central, e.crc);
        u32le(&mut central, csize);
        u32le(&mut central, usize_);
        u16le(&mut central, e.name.len() as u16);
        u16le(&mut central, extra.len() as u16);
        u16le(&mut central, 0); // comment
        u16le(&mut central, 0); // disk
        u16le(&mut central, 0); // internal attributes
        u32le(&mut central, 0); // external attributes
        u32le(&mut central, offset);
        central.extend(e.name.as_bytes());
        central.extend(&extra);
    }
    let cd_offset = out.len() as u32;
    let cd_size = central.len() as u32;
    out.extend(central);
    u32le(&mut out, 0x0605_4b50);
    u16le(&mut out, 0);
    u16le(&mut out, 0);
    u16le(&mut out, entries.len() as u16);
    u16le(&mut out, entries.len() as u16);
    u32le(&mut out, cd_size);
    u32le(&mut out, cd_offset);
    u16le(&mut out, 0);
    out
}
