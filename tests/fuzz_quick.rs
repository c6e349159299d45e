//! The fuzz targets' bodies (fuzz/bodies.rs) in the test suite: run
//! over an evenly spaced sample of the stored corpus (hundreds of EXRs,
//! thousands of scenes), over every crash found before (fuzz/regressions/),
//! and for about three seconds per target over byte mutations of those
//! inputs from a fixed seed. cargo-fuzz explores far more; this catches a
//! change that breaks an input of the kind it found.

#[path = "../fuzz/bodies.rs"]
mod bodies;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Mutation time per target.
const BUDGET: Duration = Duration::from_secs(3);
/// Corpus files run per target; fuzz/corpus/scene holds thousands.
const CORPUS_SAMPLE: usize = 150;
/// Mutants are kept below this size, as libFuzzer's default -max_len is.
const MAX_LEN: usize = 16 * 1024;

/// xorshift64*: deterministic and dependency-free.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|entries| entries.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    paths.sort();
    paths
}

/// The corpus sample and the regression inputs of `target`, with names.
fn inputs(target: &str) -> Vec<(String, Vec<u8>)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let corpus = files(&root.join("corpus").join(target));
    assert!(!corpus.is_empty(), "fuzz/corpus/{target} is empty");
    let step = corpus.len().div_ceil(CORPUS_SAMPLE);
    let mut chosen: Vec<PathBuf> = corpus.into_iter().step_by(step).collect();
    chosen.extend(files(&root.join("regressions").join(target)));
    chosen
        .into_iter()
        .map(|path| {
            let bytes = std::fs::read(&path).unwrap();
            (path.display().to_string(), bytes)
        })
        .collect()
}

/// Tokens worth splicing into scene text: numbers at the edges of what
/// the parser and the checks accept, and the syntax that nests.
const TOKENS: &[&[u8]] = &[
    b"nan",
    b"-inf",
    b"1e39",
    b"4294967296",
    b"-1",
    b"0",
    b"[",
    b"]",
    b"{",
    b"}",
    b"\"",
    b"=",
    b",",
    b"\n",
    b"[[object.children]]\n",
    b"type = \"union\"\n",
    b"\xff",
];

fn mutate(rng: &mut Rng, pool: &[(String, Vec<u8>)]) -> Vec<u8> {
    let mut data = pool[rng.below(pool.len())].1.clone();
    for _ in 0..1 + rng.below(4) {
        let len = data.len();
        match rng.below(6) {
            0 if len > 0 => {
                let i = rng.below(len);
                data[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                data[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(len + 1);
                let token = TOKENS[rng.below(TOKENS.len())];
                data.splice(i..i, token.iter().copied());
            }
            3 if len > 0 => {
                let start = rng.below(len);
                let end = (start + 1 + rng.below(64)).min(len);
                data.drain(start..end);
            }
            4 => {
                // Splice: this input's head, another's tail.
                let other = &pool[rng.below(pool.len())].1;
                let cut = rng.below(len + 1);
                let from = rng.below(other.len() + 1);
                data.truncate(cut);
                data.extend_from_slice(&other[from..]);
            }
            _ if len > 0 => {
                // Repeat a chunk, as nesting and long lists do.
                let start = rng.below(len);
                let end = (start + 1 + rng.below(256)).min(len);
                let chunk = data[start..end].to_vec();
                for _ in 0..1 + rng.below(8) {
                    data.splice(end..end, chunk.iter().copied());
                }
            }
            _ => data.push(rng.next() as u8),
        }
    }
    data.truncate(MAX_LEN);
    data
}

/// Runs `body` over every input and then over mutants until the budget is
/// spent; returns the inputs it panicked on (mutants saved to files).
fn run(target: &str, seed: u64, body: fn(&[u8])) -> (Vec<String>, usize) {
    let pool = inputs(target);
    let mut failures = Vec::new();
    for (name, bytes) in &pool {
        if catch_unwind(AssertUnwindSafe(|| body(bytes))).is_err() {
            failures.push(name.clone());
        }
    }
    let mut rng = Rng(seed);
    let started = Instant::now();
    let mut runs = pool.len();
    while started.elapsed() < BUDGET {
        let data = mutate(&mut rng, &pool);
        runs += 1;
        if catch_unwind(AssertUnwindSafe(|| body(&data))).is_err() {
            let path = std::env::temp_dir().join(format!(
                "vkmarch-fuzz-quick-{target}-{}-{runs}",
                std::process::id()
            ));
            std::fs::write(&path, &data).unwrap();
            failures.push(format!("mutant {runs}, saved to {}", path.display()));
        }
    }
    (failures, runs)
}

fn check(target: &str, seed: u64, body: fn(&[u8])) {
    let (failures, runs) = run(target, seed, body);
    eprintln!("{target}: {runs} inputs run");
    assert!(
        failures.is_empty(),
        "{target}: {} of {runs} inputs panicked (add them to fuzz/regressions/{target}):\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn scene_inputs_never_panic() {
    check("scene", 0x5ce7e, bodies::scene);
}

#[test]
fn exr_inputs_never_panic() {
    check("exr_inspect", 0xe8a, bodies::exr_inspect);
}
