//! A seeded fuzz run of the grid parser: the shipped grids, mutated at random (numbers swapped for
//! extremes, lines deleted, duplicated and swapped, bytes and TOML punctuation inserted), must give
//! a grid or an error — never a panic or a hang — and an accepted grid only jobs that pass the
//! checks. A few seconds in `make test`; `LIERL_FUZZ_GRIDS` sets a longer run.

use std::path::Path;
use std::time::{Duration, Instant};

use lierl::grid::Grid;

struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const EXTREMES: [&str; 16] = [
    "0", "-1", "1", "1e18", "1000000000000000000", "18446744073709551615", "9223372036854775807", "-9223372036854775808",
    "1e308", "nan", "inf", "-inf", "0.0", "\"\"", "[]", "\"..\"",
];
const INSERTS: [&str; 14] = ["[", "]", "\"", "=", "\n", "[[tasks]]\n", "[algorithm]\n", "[[include]]\n", "\u{0}", "\u{7}", "é", "'''", ",", "#"];

fn mutate(text: &str, rng: &mut XorShift) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..1 + rng.below(4) {
        if lines.is_empty() {
            break;
        }
        let i = rng.below(lines.len());
        match rng.below(6) {
            0 => {
                // Replace the value after "=" with an extreme.
                if let Some(eq) = lines[i].find('=') {
                    let key = lines[i][..eq].to_string();
                    lines[i] = format!("{key}= {}", EXTREMES[rng.below(EXTREMES.len())]);
                }
            }
            1 => {
                lines.remove(i);
            }
            2 => {
                let copy = lines[i].clone();
                lines.insert(i, copy);
            }
            3 => {
                let j = rng.below(lines.len());
                lines.swap(i, j);
            }
            4 => {
                let at = rng.below(lines[i].len() + 1);
                let at = (0..=at).rev().find(|&k| lines[i].is_char_boundary(k)).unwrap_or(0);
                lines[i].insert_str(at, INSERTS[rng.below(INSERTS.len())]);
            }
            _ => {
                // A number in the line, scaled up by digits appended.
                if lines[i].chars().any(|c| c.is_ascii_digit()) {
                    lines[i].push_str("000000000");
                }
            }
        }
    }
    lines.join("\n")
}

#[test]
fn mutated_grids_parse_or_fail_cleanly_and_fast() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut seeds: Vec<String> = std::fs::read_dir(root.join("experiments"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    seeds.sort();
    assert!(seeds.len() >= 5);
    let runs: usize = std::env::var("LIERL_FUZZ_GRIDS").ok().and_then(|v| v.parse().ok()).unwrap_or(4000);
    let mut rng = XorShift(0x9e3779b97f4a7c15);
    let (mut accepted, mut slowest) = (0, Duration::ZERO);
    for k in 0..runs {
        let text = mutate(&seeds[k % seeds.len()], &mut rng);
        let start = Instant::now();
        let parsed = std::panic::catch_unwind(|| Grid::parse(Path::new("fuzz.toml"), text.clone()));
        let took = start.elapsed();
        slowest = slowest.max(took);
        assert!(took < Duration::from_secs(5), "run {k} took {took:?}:\n{text}");
        match parsed {
            Err(_) => panic!("run {k}: the parser panicked on:\n{text}"),
            Ok(Ok(grid)) => {
                accepted += 1;
                assert!(!grid.jobs.is_empty(), "run {k}: an accepted grid without jobs:\n{text}");
                for job in &grid.jobs {
                    assert!(job.seed <= u32::MAX as u64 && job.total_steps >= 1 && job.algorithm.n_envs >= 1, "run {k}: {job:?}");
                    assert!(job.algorithm.learning_rate.is_finite() && job.algorithm.gamma < 1.0, "run {k}: {job:?}");
                }
            }
            Ok(Err(e)) => {
                let message = e.to_string();
                assert!(message.contains("fuzz.toml"), "run {k}: an error that does not name the file: {message}");
            }
        }
    }
    // Mutations that keep a grid valid happen too (both paths are exercised).
    assert!(accepted > runs / 20 && accepted < runs, "{accepted} of {runs} accepted");
    eprintln!("{runs} mutated grids: {accepted} accepted, slowest parse {slowest:?}");
}
