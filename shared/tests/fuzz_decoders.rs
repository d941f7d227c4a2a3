//! Every wire decoder against hostile bytes: no panic, and a clean error or a well-formed
//! value, for `FUZZ_INPUTS` inputs (10⁶ by default) plus arbitrary bytes from proptest.
//!
//! The inputs are mutations of a committed corpus of real payloads (`tests/corpus/{kind}/`,
//! taken from a recording by `tests/corpus/extract.py`): bit flips, byte and token
//! insertions, deletions, duplications, truncation, splices of two payloads, and numbers
//! replaced with extremes (`1e999`, `-0`, `NaN`, 2⁶⁴, huge exponents, deep nesting). Each
//! input goes through every decoder, so each decoder sees all 10⁶: the envelope decoder for
//! every message kind, the map patch inflater on every map that decodes, mission checks on
//! every command that decodes, and the key parser. A mutant that decodes must encode again
//! (no NaN or infinity can hide in a decoded value).

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use shared::codec::{Envelope, Message, decode, encode};
use shared::geodesy::{Geodetic, LocalNed};
use shared::keys;
use shared::messages::{
    AcousticFix, CameraFrame, Command, CommandReply, Detections, Health, Heartbeat, MapUpdate,
    PlannedPath, VesselState, WorldView,
};
use shared::mission::{MissionSpec, MissionStatus, TaskScore, resolve_waypoints};

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus")
}

/// `(kind, payload)` of every corpus file.
fn corpus() -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut kinds: Vec<_> = std::fs::read_dir(corpus_dir())
        .expect("corpus directory")
        .filter_map(Result::ok)
        .filter(|e| e.path().is_dir())
        .collect();
    kinds.sort_by_key(|e| e.path());
    for kind in kinds {
        let mut files: Vec<_> = std::fs::read_dir(kind.path())
            .expect("kind directory")
            .filter_map(Result::ok)
            .map(|e| e.path())
            .collect();
        files.sort();
        for f in files {
            let name = kind.file_name().to_string_lossy().into_owned();
            out.push((name, std::fs::read(&f).expect("corpus file")));
        }
    }
    out
}

/// Decode as `T`; what decodes must encode again.
fn try_kind<T: Message>(bytes: &[u8]) -> Option<Envelope<T>> {
    let env = decode::<T>(bytes).ok()?;
    if let Err(e) = encode(&env) {
        panic!("{} decoded but does not encode again: {e}", T::KIND);
    }
    Some(env)
}

/// One input through every decoder. Returns how many decoders accepted it.
fn decode_everything(bytes: &[u8]) -> usize {
    let frame = LocalNed::new(Geodetic {
        lat_rad: 1.2855_f64.to_radians(),
        lon_rad: 103.8565_f64.to_radians(),
        height_m: 0.0,
    });
    let mut accepted = 0;
    accepted += usize::from(try_kind::<VesselState>(bytes).is_some());
    accepted += usize::from(try_kind::<Detections>(bytes).is_some());
    if let Some(map) = try_kind::<MapUpdate>(bytes) {
        accepted += 1;
        for patch in &map.body.patches {
            // Bounded inflation: a claimed size is checked before anything is allocated.
            if let Ok(cells) = patch.decode() {
                assert_eq!(cells.len(), (patch.rows * patch.cols) as usize);
            }
        }
    }
    accepted += usize::from(try_kind::<PlannedPath>(bytes).is_some());
    accepted += usize::from(try_kind::<Health>(bytes).is_some());
    accepted += usize::from(try_kind::<CameraFrame>(bytes).is_some());
    accepted += usize::from(try_kind::<AcousticFix>(bytes).is_some());
    accepted += usize::from(try_kind::<WorldView>(bytes).is_some());
    accepted += usize::from(try_kind::<Heartbeat>(bytes).is_some());
    if let Some(cmd) = try_kind::<Command>(bytes) {
        accepted += 1;
        if let Command::Mission {
            mission: MissionSpec::Waypoints { waypoints },
        } = &cmd.body
        {
            let _ = resolve_waypoints(waypoints, &frame);
        }
    }
    accepted += usize::from(try_kind::<CommandReply>(bytes).is_some());
    accepted += usize::from(try_kind::<MissionStatus>(bytes).is_some());
    accepted += usize::from(try_kind::<TaskScore>(bytes).is_some());
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = keys::parse(text);
    }
    let _ = keys::parse(&String::from_utf8_lossy(&bytes[..bytes.len().min(200)]));
    accepted
}

/// A small deterministic generator (xorshift64*), so the test needs no RNG crate and a
/// failure can be replayed from its input number.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const TOKENS: &[&[u8]] = &[
    b"1e999",
    b"-1e999",
    b"NaN",
    b"Infinity",
    b"-0",
    b"18446744073709551616",
    b"-9223372036854775809",
    b"4294967296",
    b"1e-400",
    b"0.0000000000000000000000000000000001",
    b"null",
    b"true",
    b"\"\"",
    b"\"\\u0000\"",
    b"\"\\ud800\"",
    b"[]",
    b"{}",
    b"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[",
    b"\"kind\":\"health\"",
    b"\"schema\":1",
    b"\"schema\":4294967295",
    b",",
    b":",
    b"\"",
    b"\\",
    b"\xff\xfe",
];

/// Mutate `seed` (with `other` for splices) into a new input.
fn mutate(rng: &mut Rng, seed: &[u8], other: &[u8]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = v.len();
        match rng.below(9) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(len + 1);
                v.insert(i, rng.next() as u8);
            }
            2 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below(16.min(len - i));
                v.drain(i..i + n);
            }
            3 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below(64.min(len - i));
                let piece = v[i..i + n].to_vec();
                let at = rng.below(len + 1);
                v.splice(at..at, piece);
            }
            4 => v.truncate(rng.below(len + 1)),
            5 if !other.is_empty() => {
                let cut = rng.below(len + 1);
                let from = rng.below(other.len());
                v.truncate(cut);
                v.extend_from_slice(&other[from..]);
            }
            6 => {
                // Replace a number (or insert a token) with an extreme.
                let token = TOKENS[rng.below(TOKENS.len())];
                let digits: Vec<usize> = (0..len)
                    .filter(|&i| v[i].is_ascii_digit() && (i == 0 || !v[i - 1].is_ascii_digit()))
                    .collect();
                if digits.is_empty() {
                    let at = rng.below(len + 1);
                    v.splice(at..at, token.iter().copied());
                } else {
                    let start = digits[rng.below(digits.len())];
                    let mut end = start;
                    while end < len && (v[end].is_ascii_digit() || b".eE-+".contains(&v[end])) {
                        end += 1;
                    }
                    v.splice(start..end, token.iter().copied());
                }
            }
            7 => {
                let token = TOKENS[rng.below(TOKENS.len())];
                let at = rng.below(len + 1);
                v.splice(at..at, token.iter().copied());
            }
            _ if len > 0 => {
                // Overwrite a byte with an interesting one.
                let i = rng.below(len);
                const BYTES: &[u8] = b"{}[]\":,0-9eE.\\ \x00\x7f\xc3";
                v[i] = BYTES[rng.below(BYTES.len())];
            }
            _ => {}
        }
    }
    v
}

#[test]
fn the_corpus_decodes_as_its_kind() {
    let corpus = corpus();
    assert!(corpus.len() >= 13, "{} corpus files", corpus.len());
    let kinds: std::collections::BTreeSet<_> = corpus.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(kinds.len(), 13, "one directory per message kind: {kinds:?}");
    for (kind, bytes) in &corpus {
        assert_eq!(
            decode_everything(bytes),
            1,
            "a {kind} corpus file must decode as exactly one kind"
        );
    }
}

#[test]
fn a_million_mutants_of_real_payloads_never_panic_a_decoder() {
    let inputs: u64 = std::env::var("FUZZ_INPUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let corpus = corpus();
    // Small messages are most of the traffic and the cheapest to mutate; camera frames
    // (30 kB each) take one input in fifty so the run stays inside the test budget.
    let (big, small): (Vec<_>, Vec<_>) = corpus.iter().partition(|(_, b)| b.len() > 8192);
    let mut rng = Rng(0x5EED_F00D_CAFE_0001);
    let mut accepted = 0u64;
    for n in 0..inputs {
        let pool = if n % 50 == 0 && !big.is_empty() {
            &big
        } else {
            &small
        };
        let seed = &pool[rng.below(pool.len())].1;
        let other = &corpus[rng.below(corpus.len())].1;
        let input = mutate(&mut rng, seed, other);
        let result = std::panic::catch_unwind(|| decode_everything(&input));
        match result {
            Ok(k) => accepted += k as u64,
            Err(_) => panic!(
                "input {n} panicked a decoder: {:?}",
                String::from_utf8_lossy(&input)
            ),
        }
    }
    eprintln!("{inputs} mutants, {accepted} accepted by a decoder (and re-encoded)");
    // The mutator is not so destructive that nothing valid survives.
    assert!(accepted > inputs / 100, "{accepted} of {inputs} decoded");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn arbitrary_bytes_never_panic_a_decoder(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        decode_everything(&bytes);
    }
}
