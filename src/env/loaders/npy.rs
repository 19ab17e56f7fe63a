//! NumPy `.npy` arrays (every integer and float dtype NumPy writes, either byte order, C or
//! Fortran order) and `.npz` archives of them.

use std::io::Read;
use std::path::Path;

use super::LoadError;

/// An n-dimensional array in C (row-major) order, converted to f64.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

/// The element types [`parse_npy`] reads: kind ('i', 'u', 'f'), width in bytes, big-endian.
#[derive(Debug, Clone, Copy)]
struct Dtype {
    kind: u8,
    width: usize,
    big_endian: bool,
}

impl Dtype {
    /// `'<f8'`, `'>i2'`, `'|u1'`, `'=f4'`, ... (the `descr` of a simple array).
    fn parse(descr: &str) -> Option<Self> {
        let d = descr.as_bytes();
        if d.len() < 3 {
            return None;
        }
        let big_endian = match d[0] {
            b'<' | b'|' => false,
            b'>' => true,
            // Native order: every platform this runs on is little-endian.
            b'=' => cfg!(target_endian = "big"),
            _ => return None,
        };
        let width: usize = descr[2..].parse().ok()?;
        let ok = match d[1] {
            b'i' | b'u' => matches!(width, 1 | 2 | 4 | 8),
            b'f' => matches!(width, 2 | 4 | 8),
            _ => false,
        };
        ok.then_some(Self {
            kind: d[1],
            width,
            big_endian,
        })
    }

    fn value(&self, b: &[u8]) -> f64 {
        let mut buf = [0u8; 8];
        buf[..self.width].copy_from_slice(b);
        if self.big_endian {
            buf[..self.width].reverse();
        }
        macro_rules! le {
            ($t:ty, $n:expr) => {
                <$t>::from_le_bytes(buf[..$n].try_into().expect("width checked"))
            };
        }
        match (self.kind, self.width) {
            (b'i', 1) => le!(i8, 1) as f64,
            (b'i', 2) => le!(i16, 2) as f64,
            (b'i', 4) => le!(i32, 4) as f64,
            (b'i', _) => le!(i64, 8) as f64,
            (b'u', 1) => buf[0] as f64,
            (b'u', 2) => le!(u16, 2) as f64,
            (b'u', 4) => le!(u32, 4) as f64,
            (b'u', _) => le!(u64, 8) as f64,
            (_, 2) => half::f16::from_le_bytes([buf[0], buf[1]]).to_f64(),
            (_, 4) => le!(f32, 4) as f64,
            _ => le!(f64, 8),
        }
    }
}

/// The value after `'key':` in a header dict.
fn header_field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header.find(&format!("'{key}'"))? + key.len() + 2;
    Some(header[at..].trim_start().strip_prefix(':')?.trim_start())
}

/// Why reading an array failed: the reader's own error, or what is wrong with its bytes.
enum Fail {
    Io(std::io::Error),
    Bad(String),
}

impl From<String> for Fail {
    fn from(m: String) -> Self {
        Fail::Bad(m)
    }
}

impl From<&str> for Fail {
    fn from(m: &str) -> Self {
        Fail::Bad(m.into())
    }
}

/// Up to `n` bytes of `r` (fewer at its end).
fn read_up_to(r: &mut impl Read, n: usize) -> Result<Vec<u8>, Fail> {
    let mut b = Vec::with_capacity(n.min(1 << 20));
    r.take(n as u64).read_to_end(&mut b).map_err(Fail::Io)?;
    Ok(b)
}

/// What a `.npy` header declares.
struct Header {
    dtype: Dtype,
    fortran: bool,
    dims: Vec<usize>,
    /// The header's shape as written, for messages.
    shape_text: String,
    count: usize,
    /// Bytes of data the shape and dtype need.
    need: usize,
}

/// Reads and checks the header at the start of `r`, leaving `r` at the first data byte.
/// The array's size is bounded here, before any of its data is read: a compressed `.npz`
/// entry of a few kilobytes can declare (and inflate to) gigabytes.
fn read_header(r: &mut impl Read) -> Result<Header, Fail> {
    let pre = read_up_to(r, 10)?;
    if pre.len() < 10 || &pre[..6] != b"\x93NUMPY" {
        return Err("not a NumPy .npy file (bad magic)".into());
    }
    let header_len = match pre[6] {
        1 => u16::from_le_bytes([pre[8], pre[9]]) as usize,
        2 | 3 => {
            let more = read_up_to(r, 2)?;
            if more.len() < 2 {
                return Err("the header is cut short or not text".into());
            }
            u32::from_le_bytes([pre[8], pre[9], more[0], more[1]]) as usize
        }
        v => return Err(format!("unsupported .npy version {v}").into()),
    };
    let max = crate::limits::MAX_NPY_HEADER_BYTES;
    if header_len > max {
        return Err(format!(
            "the header declares {header_len} bytes, more than the limit of {max} bytes of a .npy header"
        )
        .into());
    }
    let bytes = read_up_to(r, header_len)?;
    let header = (bytes.len() == header_len)
        .then(|| std::str::from_utf8(&bytes).ok())
        .flatten()
        .ok_or("the header is cut short or not text")?;
    let descr = header_field(header, "descr").ok_or("no 'descr' in the header")?;
    let descr_text = descr
        .strip_prefix('\'')
        .and_then(|d| d.split('\'').next())
        .ok_or_else(|| {
            format!(
                "dtype {} is not a simple array type",
                descr.split(',').next().unwrap_or(descr)
            )
        })?;
    let dtype = Dtype::parse(descr_text).ok_or_else(|| {
        format!(
            "dtype '{descr_text}' is not supported (integers i1-i8, u1-u8 or floats f2, f4, f8, \
             either byte order)"
        )
    })?;
    let fortran = header_field(header, "fortran_order")
        .ok_or("no 'fortran_order' in the header")?
        .starts_with("True");
    let shape = header_field(header, "shape").ok_or("no 'shape' in the header")?;
    let inner = shape
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| format!("cannot read the shape {shape:?}"))?;
    let dims: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("cannot read the shape ({inner})"))?;
    let count = dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or("the shape overflows")?;
    let limit = crate::limits::MAX_FIELD_CELLS;
    if count as u64 > limit {
        return Err(format!(
            "shape ({inner}) holds {count} values of {} bytes, more than the limit of {limit} \
             cells of a field grid (refused before reading the data)",
            dtype.width
        )
        .into());
    }
    // At most 2^24 values of at most 8 bytes: no overflow.
    let need = count * dtype.width;
    Ok(Header {
        dtype,
        fortran,
        dims,
        shape_text: inner.to_string(),
        count,
        need,
    })
}

/// Reads the array of a `.npy` stream: its header, then exactly the data it declares.
/// Reading stops one byte past that size, so a stream that inflates without end (or a
/// zip entry whose declared size lies) costs no more than the header allows.
fn read_array(r: &mut impl Read) -> Result<NdArray, Fail> {
    let h = read_header(r)?;
    let data = read_up_to(r, h.need + 1)?;
    if data.len() != h.need {
        return Err(format!(
            "shape ({}) of {}-byte values: need {} bytes of data, the file has {}",
            h.shape_text,
            h.dtype.width,
            h.need,
            if data.len() > h.need {
                "more".to_string()
            } else {
                data.len().to_string()
            }
        )
        .into());
    }
    let (dims, count, dtype) = (h.dims, h.count, h.dtype);
    let raw: Vec<f64> = data
        .chunks_exact(dtype.width)
        .map(|c| dtype.value(c))
        .collect();
    drop(data);
    let data = if h.fortran && dims.len() > 1 {
        // Fortran order: the first index varies fastest. Walk the C-order indices.
        let mut out = Vec::with_capacity(count);
        let mut idx = vec![0usize; dims.len()];
        for _ in 0..count {
            let mut off = 0;
            let mut stride = 1;
            for (d, &i) in idx.iter().enumerate() {
                off += i * stride;
                stride *= dims[d];
            }
            out.push(raw[off]);
            for d in (0..dims.len()).rev() {
                idx[d] += 1;
                if idx[d] < dims[d] {
                    break;
                }
                idx[d] = 0;
            }
        }
        out
    } else {
        raw
    };
    Ok(NdArray { shape: dims, data })
}

/// Parses the bytes of a `.npy` file; errors are messages (the caller adds the file).
pub fn parse_npy(bytes: &[u8]) -> Result<NdArray, String> {
    read_array(&mut &bytes[..]).map_err(|f| match f {
        Fail::Bad(m) => m,
        Fail::Io(e) => e.to_string(),
    })
}

/// Reads a `.npy` file (its size bounded by its header before its data is read).
pub fn read_npy(path: &Path) -> Result<NdArray, LoadError> {
    let file = std::fs::File::open(path).map_err(LoadError::read(path))?;
    read_array(&mut std::io::BufReader::new(file)).map_err(|f| match f {
        Fail::Bad(message) => LoadError::Data {
            path: path.to_path_buf(),
            message,
        },
        Fail::Io(e) => LoadError::read(path)(e),
    })
}

/// Reads array `name` of a `.npz` archive (`np.savez` or `np.savez_compressed`); without a
/// name, the archive must hold exactly one array.
pub fn read_npz(path: &Path, name: Option<&str>) -> Result<NdArray, LoadError> {
    let bad = |message: String| LoadError::Data {
        path: path.to_path_buf(),
        message,
    };
    let file = std::fs::File::open(path).map_err(LoadError::read(path))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| bad(format!("not a readable .npz (zip) archive: {e}")))?;
    let names: Vec<String> = zip
        .file_names()
        .filter_map(|n| {
            n.ok()
                .and_then(|n| n.strip_suffix(".npy").map(str::to_string))
        })
        .collect();
    let chosen = match name {
        Some(n) if names.iter().any(|m| m == n) => n.to_string(),
        Some(n) => {
            return Err(bad(format!(
                "no array {n:?} in the archive (it has: {})",
                names.join(", ")
            )))
        }
        None if names.len() == 1 => names[0].clone(),
        None => {
            return Err(bad(format!(
                "the archive has {} arrays ({}): choose one with npz_array",
                names.len(),
                names.join(", ")
            )))
        }
    };
    let mut entry = zip
        .by_name(&format!("{chosen}.npy"))
        .map_err(|e| bad(format!("array {chosen:?}: {e}")))?;
    // The entry's declared (uncompressed) size is not trusted: the array's own header
    // bounds what is inflated (see `read_array`).
    read_array(&mut entry).map_err(|f| match f {
        Fail::Bad(m) => bad(format!("array {chosen:?}: {m}")),
        Fail::Io(e) => bad(format!("array {chosen:?}: cannot decompress: {e}")),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dtypes_decode_either_byte_order() {
        let d = Dtype::parse(">i2").unwrap();
        assert_eq!(d.value(&[0xff, 0xfe]), -2.0);
        let d = Dtype::parse("<i2").unwrap();
        assert_eq!(d.value(&[0xfe, 0xff]), -2.0);
        let d = Dtype::parse("|u1").unwrap();
        assert_eq!(d.value(&[200]), 200.0);
        // 0x3c00 is 1.0 in IEEE half precision, 0xc000 is -2.0.
        assert_eq!(Dtype::parse("<f2").unwrap().value(&[0x00, 0x3c]), 1.0);
        assert_eq!(Dtype::parse(">f2").unwrap().value(&[0xc0, 0x00]), -2.0);
        for bad in ["<c16", "<f16", "<i3", "O", "<U4", "xf8", "<b1"] {
            assert!(Dtype::parse(bad).is_none(), "{bad}");
        }
    }

    /// A `.npy` header followed by zeros without end, counting the bytes handed out.
    struct Endless {
        head: Vec<u8>,
        served: usize,
    }

    impl Read for Endless {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = buf.len();
            for (k, b) in buf.iter_mut().enumerate() {
                *b = self.head.get(self.served + k).copied().unwrap_or(0);
            }
            self.served += n;
            Ok(n)
        }
    }

    fn header(shape: &str) -> Vec<u8> {
        let h = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({shape}), }}\n");
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((h.len() as u16).to_le_bytes());
        b.extend(h.as_bytes());
        b
    }

    #[test]
    fn sizes_are_bounded_before_any_data_is_read() {
        // A version-2 header declaring 4 GiB: refused from its 12-byte preamble.
        let mut b = b"\x93NUMPY\x02\x00".to_vec();
        b.extend(u32::MAX.to_le_bytes());
        let e = parse_npy(&b).unwrap_err();
        assert!(e.contains("4294967295") && e.contains("1048576"), "{e}");
        // A shape past the cell limit: refused from the header, no data read.
        let head = header("4096, 4097");
        let mut r = Endless {
            head: head.clone(),
            served: 0,
        };
        let Err(Fail::Bad(e)) = read_array(&mut r) else {
            panic!("expected a refusal")
        };
        assert!(e.contains("16781312") && e.contains("16777216"), "{e}");
        assert!(r.served <= head.len(), "{} bytes read", r.served);
        // Within the limit, a stream that never ends is read one byte past the data.
        let head = header("3, 4");
        let mut r = Endless {
            head: head.clone(),
            served: 0,
        };
        let Err(Fail::Bad(e)) = read_array(&mut r) else {
            panic!("expected a refusal")
        };
        assert!(e.contains("need 96 bytes") && e.contains("has more"), "{e}");
        assert_eq!(r.served, head.len() + 97);
    }
}
