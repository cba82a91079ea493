//! Mutations of valid binary frames for the proptest suites (cargo-fuzz has libFuzzer's own).
//! Indices are proptest `Index`es, so a mutation applies to an input of any length.

use proptest::prelude::*;
use proptest::sample::{select, Index};

/// One change to a binary frame.
#[derive(Debug, Clone)]
pub enum ByteMutation {
    /// Flip bit `1 << bit` of one byte.
    Flip(Index, u8),
    /// Set one byte to a value that means something to bincode (varint markers, 0, 1, 0xff).
    Set(Index, u8),
    /// Keep a prefix.
    Truncate(Index),
    /// Append bytes.
    Extend(Vec<u8>),
    /// Insert bytes.
    Insert(Index, Vec<u8>),
    /// Remove up to n bytes.
    Remove(Index, usize),
    /// Replace the varint that starts at a byte (a length, a count, an id) with another value.
    Varint(Index, u64),
    /// Copy a run of the frame over another place.
    Copy(Index, Index, usize),
}

/// Values a forged length or count tries: the edges of the varint widths, of the limits, of u64.
pub const INTERESTING_U64: [u64; 16] = [
    0,
    1,
    250,
    251,
    255,
    256,
    65_535,
    65_536,
    (1 << 20) + 1,
    64 << 20,
    (64 << 20) + 1,
    u32::MAX as u64,
    u32::MAX as u64 + 1,
    1 << 40,
    1 << 60,
    u64::MAX,
];

pub fn byte_mutation() -> impl Strategy<Value = ByteMutation> {
    let special = select(vec![0u8, 1, 2, 0x7f, 0x80, 250, 251, 252, 253, 254, 255]);
    prop_oneof![
        3 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| ByteMutation::Flip(i, b)),
        2 => (any::<Index>(), special).prop_map(|(i, v)| ByteMutation::Set(i, v)),
        1 => any::<Index>().prop_map(ByteMutation::Truncate),
        1 => proptest::collection::vec(any::<u8>(), 1..16).prop_map(ByteMutation::Extend),
        1 => (any::<Index>(), proptest::collection::vec(any::<u8>(), 1..16)).prop_map(|(i, b)| ByteMutation::Insert(i, b)),
        1 => (any::<Index>(), 1usize..16).prop_map(|(i, n)| ByteMutation::Remove(i, n)),
        3 => (any::<Index>(), prop_oneof![select(INTERESTING_U64.to_vec()), any::<u64>()])
            .prop_map(|(i, v)| ByteMutation::Varint(i, v)),
        1 => (any::<Index>(), any::<Index>(), 1usize..32).prop_map(|(a, b, n)| ByteMutation::Copy(a, b, n)),
    ]
}

/// bincode 2's varint of `v` (standard config).
pub fn varint(v: u64) -> Vec<u8> {
    match v {
        0..=250 => vec![v as u8],
        251..=0xffff => [&[251u8][..], &(v as u16).to_le_bytes()].concat(),
        0x1_0000..=0xffff_ffff => [&[252u8][..], &(v as u32).to_le_bytes()].concat(),
        _ => [&[253u8][..], &v.to_le_bytes()].concat(),
    }
}

/// How many bytes the varint starting with `first` takes.
fn varint_len(first: u8) -> usize {
    match first {
        251 => 3,
        252 => 5,
        253 => 9,
        254 => 17,
        _ => 1,
    }
}

pub fn apply_bytes(bytes: &mut Vec<u8>, m: &ByteMutation) {
    let at = |i: &Index, len: usize| if len == 0 { 0 } else { i.index(len) };
    match m {
        ByteMutation::Flip(i, bit) if !bytes.is_empty() => {
            let k = at(i, bytes.len());
            bytes[k] ^= 1 << bit;
        }
        ByteMutation::Set(i, v) if !bytes.is_empty() => {
            let k = at(i, bytes.len());
            bytes[k] = *v;
        }
        ByteMutation::Truncate(i) => bytes.truncate(at(i, bytes.len() + 1)),
        ByteMutation::Extend(b) => bytes.extend_from_slice(b),
        ByteMutation::Insert(i, b) => {
            let k = at(i, bytes.len() + 1);
            bytes.splice(k..k, b.iter().copied());
        }
        ByteMutation::Remove(i, n) if !bytes.is_empty() => {
            let k = at(i, bytes.len());
            bytes.drain(k..(k + n).min(bytes.len()));
        }
        ByteMutation::Varint(i, v) if !bytes.is_empty() => {
            let k = at(i, bytes.len());
            let end = (k + varint_len(bytes[k])).min(bytes.len());
            bytes.splice(k..end, varint(*v));
        }
        ByteMutation::Copy(from, to, n) if !bytes.is_empty() => {
            let (a, b) = (at(from, bytes.len()), at(to, bytes.len()));
            let run: Vec<u8> = bytes[a..(a + n).min(bytes.len())].to_vec();
            let end = (b + run.len()).min(bytes.len());
            bytes.splice(b..end, run);
        }
        _ => {}
    }
}
