//! Fuzz generators for issue 25 (sweep): sweep files whose `[grid]` mixes tables and the
//! dotted keys inside them, one key spelled twice, and values that are equal as numbers
//! (0.0 and -0.0, 1 and 1.0, also inside inline tables). Each file is read (never run):
//! refused with an error naming the file exactly when two keys overlap, a key repeats or
//! a key's values repeat (or a key is not a config key), parsed otherwise — never a panic.

use proptest::prelude::*;

use gpomcp::experiment::sweep::Sweep;

/// Number literals, several of them equal as numbers.
const FLOATS: &[&str] = &["0.0", "-0.0", "0", "1", "1.0", "2.5", "3", "10.0"];
const GAMMAS: &[&str] = &["0.5", "0.50", "5e-1", "0.8", "0.9"];
const SHAPES: &[&str] = &["1", "1.0", "2.0", "0.5"];
const STEPS: &[&str] = &["4", "5", "6"];

/// A sweepable key: its name and its values, each as (TOML text, the numbers it holds:
/// what an independent reading says makes two values the same).
struct Key {
    name: &'static str,
    /// Whether the name is a config key (the others are refused as unknown or malformed).
    valid: bool,
    values: fn(usize) -> (String, Vec<f64>),
    choices: usize,
}

fn number(list: &[&str], i: usize) -> (String, Vec<f64>) {
    let t = list[i % list.len()];
    (t.to_string(), vec![t.parse().unwrap()])
}

fn keys() -> Vec<Key> {
    vec![
        Key {
            name: "reward.c",
            valid: true,
            values: |i| number(FLOATS, i),
            choices: FLOATS.len(),
        },
        Key {
            name: "reward",
            valid: true,
            values: |i| {
                let (t, n) = number(FLOATS, i);
                (format!("{{ c = {t} }}"), n)
            },
            choices: FLOATS.len(),
        },
        Key {
            name: "planner.gamma",
            valid: true,
            values: |i| number(GAMMAS, i),
            choices: GAMMAS.len(),
        },
        Key {
            name: "planner",
            valid: true,
            values: |i| {
                let (t, n) = number(GAMMAS, i);
                (format!("{{ gamma = {t} }}"), n)
            },
            choices: GAMMAS.len(),
        },
        Key {
            name: "episode.allocation",
            valid: true,
            values: |i| {
                let (a, x) = number(SHAPES, i / SHAPES.len());
                let (b, y) = number(SHAPES, i);
                (
                    format!("{{ kind = \"beta\", alpha = {a}, beta = {b} }}"),
                    vec![x[0], y[0]],
                )
            },
            choices: SHAPES.len() * SHAPES.len(),
        },
        Key {
            name: "episode.steps",
            valid: true,
            values: |i| number(STEPS, i),
            choices: STEPS.len(),
        },
        Key {
            name: "episode",
            valid: true,
            values: |i| {
                let (t, n) = number(STEPS, i);
                (format!("{{ steps = {t}, total_simulations = 30 }}"), n)
            },
            choices: STEPS.len(),
        },
        Key {
            name: "reward..c",
            valid: false,
            values: |i| number(FLOATS, i),
            choices: FLOATS.len(),
        },
        Key {
            name: "reward.cc",
            valid: false,
            values: |i| number(FLOATS, i),
            choices: FLOATS.len(),
        },
    ]
}

/// (key, quoted with '…' instead of "…", value choices).
fn entries() -> impl Strategy<Value = Vec<(usize, bool, Vec<usize>)>> {
    let n = keys().len();
    prop::collection::vec(
        (
            0..n,
            any::<bool>(),
            prop::collection::vec(0usize..64, 1..=3),
        ),
        1..=3,
    )
}

/// Whether `a` and `b` name overlapping parts of a config (independently of the
/// library's check): equal, or one a prefix of the other ending at a dot.
fn overlap(a: &str, b: &str) -> bool {
    a == b || b.starts_with(&format!("{a}.")) || a.starts_with(&format!("{b}."))
}

#[test]
fn sweep_files_with_overlapping_keys_or_equal_values_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("base.toml"),
        "[environment]\nkind = \"dynamic\"\n[gp]\nmean = 0.0\noutputscale = 1.0\nlengthscale = 2.0\nnoise = 0.1\n[episode]\nsteps = 6\ntotal_simulations = 30\n",
    )
    .unwrap();
    let path = dir.path().join("fuzz-sweep.toml");
    let keys = keys();
    let (refused, parsed) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    super::runner(48)
        .run(&entries(), |entries| {
            let mut text = String::from("base = \"base.toml\"\nseeds = [0]\n[grid]\n");
            let mut names: Vec<&str> = Vec::new();
            let mut repeated_value = false;
            let mut valid = true;
            for (k, single, choices) in &entries {
                let key = &keys[*k];
                let values: Vec<(String, Vec<f64>)> = choices
                    .iter()
                    .map(|&c| (key.values)(c % key.choices))
                    .collect();
                // Same numbers (f64 ==: -0.0 == 0.0, 1 == 1.0) are the same value.
                for (i, a) in values.iter().enumerate() {
                    repeated_value |= values[..i].iter().any(|b| b.1 == a.1);
                }
                valid &= key.valid;
                let texts: Vec<&str> = values.iter().map(|v| v.0.as_str()).collect();
                let quoted = if *single {
                    format!("'{}'", key.name)
                } else {
                    format!("\"{}\"", key.name)
                };
                text.push_str(&format!("{quoted} = [{}]\n", texts.join(", ")));
                names.push(key.name);
            }
            let overlapping = names
                .iter()
                .enumerate()
                .find_map(|(i, a)| names[..i].iter().find(|b| overlap(a, b)).map(|b| (*b, *a)));
            std::fs::write(&path, &text).unwrap();
            let result = Sweep::from_path(&path);
            let expect_refused = overlapping.is_some() || repeated_value || !valid;
            match result {
                Ok(sweep) => {
                    prop_assert!(!expect_refused, "accepted:\n{text}");
                    let combos: usize = entries.iter().map(|e| e.2.len()).product();
                    prop_assert_eq!(sweep.combos.len(), combos);
                    parsed.set(parsed.get() + 1);
                }
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(expect_refused, "refused:\n{text}{msg}");
                    prop_assert!(msg.contains("fuzz-sweep.toml"), "{msg}");
                    // Two distinct overlapping keys (nothing else wrong): both named.
                    if let Some((a, b)) = overlapping {
                        if a != b && valid {
                            prop_assert!(msg.contains(a) && msg.contains(b), "{text}{msg}");
                        }
                    }
                    refused.set(refused.get() + 1);
                }
            }
            Ok(())
        })
        .unwrap();
    // Both outcomes were drawn (the generator is not degenerate).
    let (refused, parsed) = (refused.get(), parsed.get());
    assert!(
        refused > 0 && parsed > 0,
        "refused {refused}, parsed {parsed}"
    );
}
