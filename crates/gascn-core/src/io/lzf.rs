//! LZF (liblzf's format), as PCD's `binary_compressed` uses it.
//!
//! Written here rather than taken from crates.io: the `lzf` crate is marked deprecated by its
//! author, and we need a decompressor that is bounded by the size the caller expects (a
//! lying header must not make it allocate or write past that) — about forty lines.

/// Decompresses `input` into exactly `expected` bytes.
///
/// Fails (with a message) on a back-reference before the start of the output, a run past the
/// end of the input, or output that would be longer or shorter than `expected`. Never
/// allocates more than `expected` bytes.
pub(crate) fn decompress(input: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    let mut out: Vec<u8> = Vec::with_capacity(expected);
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = usize::from(input[ip]);
        ip += 1;
        if ctrl < 32 {
            // A literal run of ctrl + 1 bytes.
            let len = ctrl + 1;
            let lit = input.get(ip..ip + len).ok_or_else(|| {
                format!("literal run past the end of the compressed data (byte {ip})")
            })?;
            if out.len() + len > expected {
                return Err(format!(
                    "decompresses to more than the {expected} bytes declared"
                ));
            }
            out.extend_from_slice(lit);
            ip += len;
        } else {
            // A back-reference: length in the top 3 bits (7 = read one more byte), offset in
            // the low 5 bits and the next byte.
            let mut len = ctrl >> 5;
            if len == 7 {
                len += usize::from(*input.get(ip).ok_or("back-reference cut off at the end")?);
                ip += 1;
            }
            len += 2;
            let low = usize::from(*input.get(ip).ok_or("back-reference cut off at the end")?);
            ip += 1;
            let distance = ((ctrl & 0x1f) << 8) + low + 1;
            let start = out.len().checked_sub(distance).ok_or_else(|| {
                format!(
                    "back-reference {distance} bytes back at output byte {}",
                    out.len()
                )
            })?;
            if out.len() + len > expected {
                return Err(format!(
                    "decompresses to more than the {expected} bytes declared"
                ));
            }
            // Byte by byte: the source may overlap what is being written (a repeat).
            for k in 0..len {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    if out.len() != expected {
        return Err(format!(
            "decompresses to {} bytes, but {expected} were declared",
            out.len()
        ));
    }
    Ok(out)
}

/// Compresses `input` (hash-chain-free greedy LZF, as liblzf does at its default level).
pub(crate) fn compress(input: &[u8]) -> Vec<u8> {
    const HASH_BITS: u32 = 14;
    const MAX_DISTANCE: usize = 1 << 13;
    const MAX_LEN: usize = 264; // 2 + 7 + 255
    let mut out = Vec::with_capacity(input.len() + input.len() / 32 + 1);
    let mut table = vec![usize::MAX; 1 << HASH_BITS];
    let hash = |b: &[u8]| {
        let v = u32::from(b[0]) << 16 | u32::from(b[1]) << 8 | u32::from(b[2]);
        (v.wrapping_mul(2_654_435_761) >> (32 - HASH_BITS)) as usize
    };
    let mut lit_start = 0;
    let mut ip = 0;
    while ip + 3 <= input.len() {
        let h = hash(&input[ip..ip + 3]);
        let candidate = table[h];
        table[h] = ip;
        if candidate != usize::MAX
            && ip - candidate <= MAX_DISTANCE
            && input[candidate..candidate + 3] == input[ip..ip + 3]
        {
            let max = (input.len() - ip).min(MAX_LEN);
            let mut len = 3;
            while len < max && input[candidate + len] == input[ip + len] {
                len += 1;
            }
            push_literals(&mut out, &input[lit_start..ip]);
            let off = ip - candidate - 1; // < 8192
            let l = len - 2; // 1..=262
            if l < 7 {
                out.push(((l << 5) | (off >> 8)) as u8);
            } else {
                out.push(((7 << 5) | (off >> 8)) as u8);
                out.push((l - 7) as u8);
            }
            out.push((off & 0xff) as u8);
            ip += len;
            lit_start = ip;
        } else {
            ip += 1;
        }
    }
    push_literals(&mut out, &input[lit_start..]);
    out
}

fn push_literals(out: &mut Vec<u8>, lits: &[u8]) {
    for run in lits.chunks(32) {
        out.push((run.len() - 1) as u8);
        out.extend_from_slice(run);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn round_trips_repetitive_and_random_data() {
        let mut data: Vec<u8> = (0..5000u32).map(|i| (i % 7) as u8).collect();
        data.extend((0..3000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
        data.extend(std::iter::repeat_n(42u8, 1000));
        let c = compress(&data);
        assert!(c.len() < data.len());
        assert_eq!(decompress(&c, data.len()).expect("valid stream"), data);
        assert_eq!(
            decompress(&compress(&[]), 0).expect("empty"),
            Vec::<u8>::new()
        );
    }

    #[test]
    fn rejects_lies() {
        let c = compress(b"abcabcabcabcabcabc");
        assert!(decompress(&c, 17).is_err());
        assert!(decompress(&c, 19).is_err());
        // A back-reference into nothing.
        assert!(decompress(&[0x20, 0x05], 10).is_err());
        // A literal run past the end.
        assert!(decompress(&[0x05, b'a'], 6).is_err());
    }

    proptest! {
        #[test]
        fn round_trip(data in proptest::collection::vec(0u8..4, 0..2000)) {
            let c = compress(&data);
            prop_assert_eq!(decompress(&c, data.len()).expect("valid stream"), data);
        }
    }
}
