//! Mutations of one input: byte and bit flips, insertions, deletions, repeats, splices with another
//! corpus entry, dictionary tokens, and structure-aware ones: numbers in text replaced by boundary
//! values, lines duplicated, dropped, swapped or repeated (YAML keys, XML elements), and aligned
//! 32- and 64-bit words of binary input set to boundary integers and floats.

use rand::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Numbers that break parsers and arithmetic, as text.
const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "2",
    "3",
    "13",
    "0.5",
    "-0.5",
    "1e-9",
    "1e-300",
    "5e-324",
    "1e9",
    "1e300",
    "-1e300",
    "1e309",
    "nan",
    "NaN",
    ".nan",
    "inf",
    "-inf",
    ".inf",
    "-.inf",
    "255",
    "256",
    "65535",
    "65536",
    "2147483647",
    "2147483648",
    "-2147483649",
    "4294967295",
    "4294967296",
    "9007199254740993",
    "18446744073709551615",
    "18446744073709551616",
    "1e18",
    "0x10",
    "1_000",
    "100000",
    "1000000000000",
    "4096",
    "4097",
    "360",
    "361",
    "12",
    "20001",
    "5001",
];

const U32S: &[u32] = &[
    0,
    1,
    2,
    3,
    4,
    7,
    8,
    12,
    13,
    255,
    256,
    360,
    361,
    4096,
    4097,
    5001,
    20_001,
    65_535,
    65_536,
    100_000,
    1 << 20,
    1 << 24,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_fffe,
    0xffff_ffff,
];

const F64S: &[f64] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    2.0,
    0.8,
    1e-9,
    1e-300,
    f64::MIN_POSITIVE,
    1e9,
    1e300,
    -1e300,
    f64::MAX,
    f64::MIN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
    std::f64::consts::PI,
    1e-6,
];

fn range(rng: &mut Xoshiro256PlusPlus, len: usize, max: usize) -> (usize, usize) {
    if len == 0 {
        return (0, 0);
    }
    let a = rng.random_range(0..len);
    let n = rng.random_range(1..=max.max(1)).min(len - a);
    (a, n)
}

fn pick<'a, T>(rng: &mut Xoshiro256PlusPlus, v: &'a [T]) -> &'a T {
    &v[rng.random_range(0..v.len())]
}

/// Line starts of `d` (and its length).
fn lines(d: &[u8]) -> Vec<usize> {
    let mut v = vec![0];
    v.extend(
        d.iter()
            .enumerate()
            .filter(|(_, &b)| b == b'\n')
            .map(|(i, _)| i + 1),
    );
    if *v.last().unwrap_or(&0) != d.len() {
        v.push(d.len());
    }
    v
}

/// A random whole line `[a, b)`.
fn line(rng: &mut Xoshiro256PlusPlus, d: &[u8]) -> Option<(usize, usize)> {
    let l = lines(d);
    if l.len() < 2 {
        return None;
    }
    let i = rng.random_range(0..l.len() - 1);
    Some((l[i], l[i + 1]))
}

fn is_num(b: u8) -> bool {
    b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.' | b'e' | b'E')
}

/// Replace the number at or after a random position by a boundary value.
fn number(rng: &mut Xoshiro256PlusPlus, d: &mut Vec<u8>) -> bool {
    if d.is_empty() {
        return false;
    }
    let from = rng.random_range(0..d.len());
    let Some(s) = (from..d.len())
        .chain(0..from)
        .find(|&i| d[i].is_ascii_digit())
    else {
        return false;
    };
    let mut a = s;
    while a > 0 && is_num(d[a - 1]) {
        a -= 1;
    }
    let mut b = s;
    while b < d.len() && is_num(d[b]) {
        b += 1;
    }
    let v = pick(rng, NUMBERS).as_bytes();
    d.splice(a..b, v.iter().copied());
    true
}

fn line_op(rng: &mut Xoshiro256PlusPlus, d: &mut Vec<u8>) -> bool {
    let Some((a, b)) = line(rng, d) else {
        return false;
    };
    let l = d[a..b].to_vec();
    match rng.random_range(0..4) {
        0 => {
            d.drain(a..b);
        }
        1 => {
            let times = *pick(rng, &[1usize, 2, 3, 16, 64, 200]);
            let at = b;
            d.splice(at..at, l.iter().copied().cycle().take(l.len() * times));
        }
        2 => {
            let Some((c, e)) = line(rng, d) else {
                return false;
            };
            if e <= a || c >= b {
                let other = d[c..e].to_vec();
                let (first, second) = if c < a {
                    ((c, e, l), (a, b, other))
                } else {
                    ((a, b, other), (c, e, l))
                };
                // Replace the later range first so the earlier offsets stay valid.
                d.splice(second.0..second.1, second.2);
                d.splice(first.0..first.1, first.2);
            }
        }
        _ => {
            // Indent or dedent (YAML nesting).
            if rng.random_bool(0.5) {
                d.splice(a..a, *b"  ");
            } else if d[a..b].starts_with(b"  ") {
                d.drain(a..a + 2);
            }
        }
    }
    true
}

fn binary_word(rng: &mut Xoshiro256PlusPlus, d: &mut [u8]) -> bool {
    if d.len() < 8 {
        return false;
    }
    if rng.random_bool(0.5) {
        let i = rng.random_range(0..d.len() / 4) * 4;
        let v = pick(rng, U32S).to_le_bytes();
        d[i..i + 4].copy_from_slice(&v);
    } else {
        let i = rng.random_range(0..d.len() / 8) * 8;
        let v = pick(rng, F64S).to_le_bytes();
        d[i..i + 8].copy_from_slice(&v);
    }
    true
}

/// One mutation of `d`. `dict`: tokens of the target's format; `other`: another corpus entry.
pub fn mutate_once(
    rng: &mut Xoshiro256PlusPlus,
    d: &mut Vec<u8>,
    dict: &[&str],
    other: &[u8],
    text: bool,
) {
    let len = d.len();
    let done = match rng.random_range(0..12) {
        0 if len > 0 => {
            let i = rng.random_range(0..len);
            d[i] ^= 1 << rng.random_range(0..8);
            true
        }
        1 if len > 0 => {
            let i = rng.random_range(0..len);
            d[i] = *pick(rng, b"\x00\xff\x7f\x80 \n\t\"'<>/:=-.,[]{}#&*!|01239eE");
            true
        }
        2 if len > 0 => {
            let (a, n) = range(rng, len, 16.max(len / 8));
            d.drain(a..a + n);
            true
        }
        3 => {
            let at = rng.random_range(0..=len);
            let n = rng.random_range(1..=8);
            let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
            d.splice(at..at, bytes);
            true
        }
        4 if len > 0 => {
            let (a, n) = range(rng, len, 64);
            let chunk = d[a..a + n].to_vec();
            let times = *pick(rng, &[1usize, 2, 4, 32, 1000]);
            let at = rng.random_range(0..=len);
            d.splice(at..at, chunk.iter().copied().cycle().take(n * times));
            true
        }
        5 if !other.is_empty() => {
            let (a, n) = range(rng, other.len(), 256);
            let at = rng.random_range(0..=len);
            if rng.random_bool(0.5) {
                d.splice(at..at, other[a..a + n].iter().copied());
            } else {
                d.truncate(at);
                d.extend_from_slice(&other[a..]);
            }
            true
        }
        6 | 7 if !dict.is_empty() => {
            let t = pick(rng, dict).as_bytes();
            let at = rng.random_range(0..=len);
            if rng.random_bool(0.5) || at == len {
                d.splice(at..at, t.iter().copied());
            } else {
                let end = (at + t.len()).min(len);
                d.splice(at..end, t.iter().copied());
            }
            true
        }
        8 | 9 if text => number(rng, d) || line_op(rng, d),
        8 | 9 => binary_word(rng, d),
        10 if text => line_op(rng, d),
        11 if len > 0 => {
            d.truncate(rng.random_range(0..len));
            true
        }
        _ => false,
    };
    if !done {
        let at = rng.random_range(0..=len);
        d.insert(at, rng.random());
    }
}

/// A child of `parent`: one to eight stacked mutations, cut to `max_len` bytes.
pub fn child(
    rng: &mut Xoshiro256PlusPlus,
    parent: &[u8],
    other: &[u8],
    dict: &[&str],
    text: bool,
    max_len: usize,
) -> Vec<u8> {
    let mut d = parent.to_vec();
    let n = 1 << rng.random_range(0..4);
    for _ in 0..n.min(8) {
        mutate_once(rng, &mut d, dict, other, text);
    }
    d.truncate(max_len);
    d
}
