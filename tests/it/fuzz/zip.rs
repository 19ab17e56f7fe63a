//! Fuzz generators for issue 25 (zip): `.npz` archives whose `.npy` entries declare huge
//! shapes over tiny compressed payloads of zeros, whose zip headers lie about the
//! uncompressed size (zero, small, 4 GiB, 2^40 in a zip64 field), whose deflate streams
//! are cut short or whose CRC is wrong. Run in process: each must load (only an honest,
//! complete array within the limit does) or be an error naming the file (and the limit,
//! where the header's shape exceeds it) — never a panic, and never an allocation of the
//! declared sizes, which are kept far beyond memory (2^40 cells, a 2^40-byte entry) so
//! that a loader trusting them would abort the test binary.

use proptest::prelude::*;

// The builder is shared with the other theme (fuzz/zip.rs, reliability/files.rs), whose
// module is private to its parent: each includes the file.
#[allow(clippy::duplicate_mod)]
#[path = "npz_build.rs"]
mod npz_build;

use npz_build::Entry;

/// What the zip headers say the entry inflates to.
#[derive(Debug, Clone, Copy)]
enum Declared {
    Honest,
    Zero,
    Small(u64),
    /// 0xFFFF_FFFE bytes: the most a plain (non-zip64) header says.
    Max32,
    /// 2^40 bytes in a zip64 extra field.
    Zip64Huge,
}

/// How many zero bytes follow the `.npy` header in the stream.
#[derive(Debug, Clone, Copy)]
enum Payload {
    /// Exactly what the shape needs (only for shapes small enough to write).
    Exact,
    /// This many zeros (fewer than a big shape needs).
    Zeros(u64),
    /// What the shape needs and this many more.
    Extra(u64),
}

#[derive(Debug, Clone)]
struct Case {
    descr: &'static str,
    dims: Vec<u64>,
    payload: Payload,
    declared: Declared,
    /// Keep this fraction of the compressed stream (cut short).
    cut: Option<f64>,
    bad_crc: bool,
    stored: bool,
}

fn width(descr: &str) -> u64 {
    descr[2..].parse().unwrap()
}

/// The shape's cell count (`None` when it overflows u64).
fn cells(dims: &[u64]) -> Option<u64> {
    dims.iter().try_fold(1u64, |a, &d| a.checked_mul(d))
}

fn case() -> impl Strategy<Value = Case> {
    let dims = prop_oneof![
        3 => (1u64..6, 1u64..6).prop_map(|(a, b)| vec![a, b]),
        1 => (1u64..40).prop_map(|a| vec![a]),
        // 2^40 cells, the 16384 × 8192, one cell past the limit, 2^50 in 3-D.
        1 => Just(vec![1 << 20, 1 << 20]),
        1 => Just(vec![16384, 8192]),
        1 => Just(vec![(1 << 24) + 1]),
        1 => Just(vec![1 << 10, 1 << 10, 1 << 30]),
    ];
    let payload = prop_oneof![
        3 => Just(Payload::Exact),
        2 => (0u64..70_000).prop_map(Payload::Zeros),
        // A real bomb: 64 MiB of zeros in about 400 kB.
        1 => Just(Payload::Zeros(64 << 20)),
        1 => (1u64..300).prop_map(Payload::Extra),
    ];
    let declared = prop_oneof![
        3 => Just(Declared::Honest),
        1 => Just(Declared::Zero),
        1 => (1u64..1000).prop_map(Declared::Small),
        1 => Just(Declared::Max32),
        1 => Just(Declared::Zip64Huge),
    ];
    (
        prop_oneof![Just("<f8"), Just("|u1"), Just("<f2")],
        dims,
        payload,
        declared,
        prop::option::weighted(0.2, 0.0f64..1.0),
        prop::bool::weighted(0.15),
        prop::bool::weighted(0.15),
    )
        .prop_map(
            |(descr, dims, payload, declared, cut, bad_crc, stored)| Case {
                descr,
                dims,
                payload,
                declared,
                cut,
                bad_crc,
                stored,
            },
        )
}

/// The archive of `c`, and whether it is an honest, complete array (the one kind that
/// must load).
fn archive(c: &Case) -> (Vec<u8>, bool) {
    let shape: Vec<String> = c.dims.iter().map(u64::to_string).collect();
    let shape = if c.dims.len() == 1 {
        format!("{},", shape[0])
    } else {
        shape.join(", ")
    };
    let header = npz_build::npy_header(c.descr, &shape);
    // Data the shape needs, when that is small enough to write (a huge shape gets at most
    // a few MiB).
    let need = cells(&c.dims)
        .and_then(|n| n.checked_mul(width(c.descr)))
        .filter(|&b| b <= 4 << 20);
    let (zeros, exact) = match (c.payload, need) {
        (Payload::Exact, Some(n)) => (n, true),
        (Payload::Exact, None) => (1 << 20, false),
        (Payload::Zeros(z), Some(n)) => (z, z == n),
        (Payload::Zeros(z), None) => (z, false),
        (Payload::Extra(x), Some(n)) => (n + x, false),
        (Payload::Extra(x), None) => (x, false),
    };
    let mut e = Entry::zeros("chl.npy", &header, zeros);
    let total = header.len() as u64 + zeros;
    if c.stored && total <= 1 << 20 {
        let mut raw = header.clone();
        raw.resize(total as usize, 0);
        e.method = 0;
        e.data = raw;
        e.declared_compressed = total;
    }
    let honest_crc = total <= 1 << 20;
    if c.bad_crc {
        e.crc ^= 0x5a5a_5a5a;
    }
    if let Some(f) = c.cut {
        let keep = (e.data.len() as f64 * f) as usize;
        e.data.truncate(keep);
        e.declared_compressed = keep as u64;
    }
    match c.declared {
        Declared::Honest => {}
        Declared::Zero => e.declared_size = 0,
        Declared::Small(s) => e.declared_size = s,
        Declared::Max32 => e.declared_size = 0xFFFF_FFFE,
        Declared::Zip64Huge => {
            e.declared_size = 1 << 40;
            e.zip64 = true;
        }
    }
    let complete = exact
        && c.cut.is_none()
        && !c.bad_crc
        && honest_crc
        && matches!(c.declared, Declared::Honest);
    (npz_build::zip(&[e]), complete)
}

#[test]
fn npz_bombs_and_lying_archives_load_or_fail_clearly() {
    use gpomcp::env::loaders::{load_raster, npy::read_npz, FileFormat, RasterOptions};
    let limit = gpomcp::limits::MAX_FIELD_CELLS;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("z.npz");
    crate::fuzz::runner(48)
        .run(&case(), |c| {
            let (bytes, complete) = archive(&c);
            std::fs::write(&path, &bytes).unwrap();
            let n = cells(&c.dims);
            match read_npz(&path, None) {
                Ok(a) => {
                    let n = n.unwrap();
                    prop_assert!(n <= limit);
                    prop_assert_eq!(a.data.len() as u64, n);
                    prop_assert!(a.data.iter().all(|&v| v == 0.0));
                    prop_assert_eq!(
                        a.shape.iter().map(|&d| d as u64).collect::<Vec<_>>(),
                        c.dims.clone()
                    );
                }
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(msg.contains("z.npz"), "{msg}");
                    // An honest, complete array within the limit loads.
                    prop_assert!(
                        !(complete && n.is_some_and(|n| n <= limit)),
                        "refused an honest array: {msg}"
                    );
                    // A shape past the limit is refused by its header (when the stream
                    // reaches it intact) with the limit in the message.
                    let intact = c.cut.is_none()
                        && matches!(
                            c.declared,
                            Declared::Honest | Declared::Max32 | Declared::Zip64Huge
                        );
                    if intact && n.is_some_and(|n| n > limit) {
                        prop_assert!(msg.contains(&limit.to_string()), "{msg}");
                    }
                }
            }
            // Through the raster loader: Ok or an error naming the file.
            let opts = RasterOptions {
                cell: 1.0,
                ..Default::default()
            };
            if let Err(e) = load_raster(&path, FileFormat::Npz, &opts) {
                let msg = e.to_string();
                prop_assert!(msg.contains("z.npz"), "{msg}");
            }
            Ok(())
        })
        .unwrap();
}
