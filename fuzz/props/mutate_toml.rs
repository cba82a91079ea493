//! Mutations of valid TOML files (scenarios, configurations) for the proptest suites
//! (cargo-fuzz has libFuzzer's own): values at the edges of their ranges or of the wrong type,
//! lines deleted, duplicated, swapped or inserted, keys misspelt, text inserted or cut, arrays
//! nested deep. Indices are proptest `Index`es, so a mutation applies to a text of any length.

use proptest::prelude::*;
use proptest::sample::{select, Index};

/// Values a mutated TOML key tries: the edges of every documented range, non-finite floats,
/// integers out of range, the wrong types, the enums' names and deep nesting.
pub const VALUES: &[&str] = &[
    "0",
    "-0.0",
    "-1",
    "1",
    "2",
    "0.5",
    "1e-300",
    "1e300",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "1e6",
    "1000001",
    "4000001",
    "200",
    "201",
    "64",
    "65",
    "18446744073709551616",
    "-9223372036854775808",
    "9223372036854775807",
    "0x7fffffff",
    "1_000",
    "10.000001",
    "5.000001",
    "20.000001",
    "1000.0001",
    "true",
    "false",
    "\"\"",
    "\"x\"",
    "\"loop\"",
    "\"static\"",
    "\"goal\"",
    "\"orca\"",
    "\"sfm\"",
    "\"segment\"",
    "\"polygon\"",
    "\"holonomic\"",
    "\"unicycle\"",
    "\"circle_crossing\"",
    "\"square_crossing\"",
    "\"mse\"",
    "\"huber\"",
    "\"crowdnav\"",
    "\"social-astar\"",
    "\"../../etc/passwd\"",
    "[]",
    "[0.0]",
    "[1.0, 2.0]",
    "[0.0, 0.0]",
    "[1.0, 2.0, 3.0]",
    "[[0.0, 0.0], [0.0, 0.0]]",
    "[[-1e9, -1e9], [1e9, 1e9]]",
    "[[-500.0, -500.0], [500.0, 500.0]]",
    "[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]",
    "[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]",
    "[1, 2]",
    "[\"a\", 1]",
    "{}",
    "{ a = 1 }",
    "1979-05-27T07:32:00Z",
    "'''x'''",
    "\"\\u0000\"",
];

/// One change to a TOML text.
#[derive(Debug, Clone)]
pub enum TextMutation {
    /// Replace the value of a `key = value` line.
    Value(Index, String),
    /// Replace one number anywhere (in arrays too).
    Number(Index, String),
    /// Multiply one number by a factor and add an offset, keeping it an integer or a float:
    /// mostly a valid file again, with other values.
    Scale(Index, f64, f64),
    DeleteLine(Index),
    DuplicateLine(Index),
    SwapLines(Index, Index),
    /// Insert a line (`key = value` or a table header).
    InsertLine(Index, String),
    /// Insert raw text at a byte position.
    InsertText(Index, String),
    /// Keep a prefix.
    Truncate(Index),
    /// Change a key's name (a typo).
    RenameKey(Index, String),
    /// Replace a value by an array nested `n` deep.
    Nest(Index, usize),
}

/// Any value: one of [`VALUES`], or a random float or integer.
pub fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => select(VALUES).prop_map(str::to_owned),
        1 => any::<f64>().prop_map(|x| if x.is_finite() { format!("{x:?}") } else { "nan".to_owned() }),
        1 => (-1e4f64..1e4).prop_map(|x| format!("{x:?}")),
        1 => any::<i64>().prop_map(|x| x.to_string()),
        1 => (0u32..300).prop_map(|x| x.to_string()),
    ]
}

/// Mutations whose inserted lines use `keys` (names and table headers of the seed files).
pub fn text_mutation(keys: Vec<String>, headers: Vec<String>) -> impl Strategy<Value = TextMutation> {
    let line = prop_oneof![
        4 => (select(keys), value()).prop_map(|(k, v)| format!("{k} = {v}")),
        1 => select(headers),
    ];
    prop_oneof![
        6 => (any::<Index>(), value()).prop_map(|(i, v)| TextMutation::Value(i, v)),
        4 => (any::<Index>(), value()).prop_map(|(i, v)| TextMutation::Number(i, v)),
        8 => (any::<Index>(), prop_oneof![0.0f64..3.0, -3.0f64..0.0, select(vec![0.0, 0.5, 2.0, 10.0, 100.0])], prop_oneof![Just(0.0), -1.0f64..1.0])
            .prop_map(|(i, f, o)| TextMutation::Scale(i, f, o)),
        1 => any::<Index>().prop_map(TextMutation::DeleteLine),
        1 => any::<Index>().prop_map(TextMutation::DuplicateLine),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| TextMutation::SwapLines(a, b)),
        3 => (any::<Index>(), line).prop_map(|(i, l)| TextMutation::InsertLine(i, l)),
        1 => (any::<Index>(), "[\\[\\]={}\",.#\\n a-z0-9\\u{0}-\\u{7f}\\u{e9}\\u{1F600}]{1,8}")
            .prop_map(|(i, s)| TextMutation::InsertText(i, s)),
        1 => any::<Index>().prop_map(TextMutation::Truncate),
        1 => (any::<Index>(), "[a-z_]{0,3}").prop_map(|(i, s)| TextMutation::RenameKey(i, s)),
        1 => (any::<Index>(), prop_oneof![1usize..8, 100usize..5000]).prop_map(|(i, n)| TextMutation::Nest(i, n)),
    ]
}

/// The keys (`key = …` lines, dotted within their table) and table headers of `texts`.
pub fn keys_and_headers(texts: &[&str]) -> (Vec<String>, Vec<String>) {
    let mut keys = Vec::new();
    let mut headers = Vec::new();
    for text in texts {
        for line in text.lines().map(str::trim) {
            if line.starts_with('[') {
                headers.push(line.split('#').next().unwrap_or(line).trim().to_owned());
            } else if let Some((k, _)) = line.split_once('=') {
                if !line.starts_with('#') {
                    keys.push(k.trim().to_owned());
                }
            }
        }
    }
    for v in [&mut keys, &mut headers] {
        v.sort();
        v.dedup();
    }
    (keys, headers)
}

/// Byte offsets where a number starts and ends, outside comments and strings.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let (mut i, mut in_string, mut in_comment) = (0, false, false);
    while i < b.len() {
        let c = b[i];
        if c == b'\n' {
            in_comment = false;
        } else if !in_comment && c == b'"' {
            in_string = !in_string;
        } else if !in_string && c == b'#' {
            in_comment = true;
        } else if !in_string
            && !in_comment
            && (c.is_ascii_digit() || c == b'-')
            && (i == 0 || !b[i - 1].is_ascii_alphanumeric() && b[i - 1] != b'_')
        {
            let start = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b"+-._".contains(&b[i])) {
                i += 1;
            }
            out.push((start, i));
            continue;
        }
        i += 1;
    }
    out
}

/// The nearest char boundary at or before byte `k`.
fn boundary(text: &str, mut k: usize) -> usize {
    k = k.min(text.len());
    while !text.is_char_boundary(k) {
        k -= 1;
    }
    k
}

pub fn apply_text(text: &str, m: &TextMutation) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let pick = |i: &Index, n: usize| if n == 0 { 0 } else { i.index(n) };
    let assignments: Vec<usize> = (0..lines.len())
        .filter(|&k| !lines[k].trim_start().starts_with(['#', '[']) && lines[k].contains('='))
        .collect();
    let join = |lines: Vec<String>| lines.join("\n") + "\n";
    match m {
        TextMutation::Value(i, _) | TextMutation::Nest(i, _) if !assignments.is_empty() => {
            let k = assignments[pick(i, assignments.len())];
            let key = lines[k].split('=').next().unwrap_or("").to_owned();
            let v = match m {
                TextMutation::Nest(_, n) => format!("{}1{}", "[".repeat(*n), "]".repeat(*n)),
                TextMutation::Value(_, v) => v.clone(),
                _ => unreachable!("matched above"),
            };
            lines[k] = format!("{key}= {v}");
            join(lines)
        }
        TextMutation::Number(i, v) => {
            let spans = numbers(text);
            if spans.is_empty() {
                return text.to_owned();
            }
            let (a, b) = spans[pick(i, spans.len())];
            format!("{}{v}{}", &text[..a], &text[b..])
        }
        TextMutation::Scale(i, factor, offset) => {
            let spans = numbers(text);
            if spans.is_empty() {
                return text.to_owned();
            }
            let (a, b) = spans[pick(i, spans.len())];
            let token = text[a..b].replace('_', "");
            let scaled = if let Ok(n) = token.parse::<i64>() {
                ((n as f64 * factor + offset).round() as i64).to_string()
            } else if let Ok(x) = token.parse::<f64>() {
                format!("{:?}", x * factor + offset)
            } else {
                return text.to_owned();
            };
            format!("{}{scaled}{}", &text[..a], &text[b..])
        }
        TextMutation::DeleteLine(i) if !lines.is_empty() => {
            lines.remove(pick(i, lines.len()));
            join(lines)
        }
        TextMutation::DuplicateLine(i) if !lines.is_empty() => {
            let k = pick(i, lines.len());
            lines.insert(k, lines[k].clone());
            join(lines)
        }
        TextMutation::SwapLines(a, b) if !lines.is_empty() => {
            let (a, b) = (pick(a, lines.len()), pick(b, lines.len()));
            lines.swap(a, b);
            join(lines)
        }
        TextMutation::InsertLine(i, l) => {
            let k = pick(i, lines.len() + 1);
            lines.insert(k, l.clone());
            join(lines)
        }
        TextMutation::InsertText(i, s) => {
            let k = boundary(text, pick(i, text.len() + 1));
            format!("{}{s}{}", &text[..k], &text[k..])
        }
        TextMutation::Truncate(i) => text[..boundary(text, pick(i, text.len() + 1))].to_owned(),
        TextMutation::RenameKey(i, s) if !assignments.is_empty() => {
            let k = assignments[pick(i, assignments.len())];
            if let Some((key, rest)) = lines[k].split_once('=') {
                lines[k] = format!("{}{s} ={rest}", key.trim_end());
            }
            join(lines)
        }
        _ => text.to_owned(),
    }
}
