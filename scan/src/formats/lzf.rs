//! LZF (liblzf's format), used by PCD `binary_compressed`. Written here so that every
//! length and back-reference is checked: corrupt input is an error, never a panic or
//! an allocation larger than the caller allowed.

/// Decompress `input` into exactly `expected` bytes; `None` when the data is corrupt
/// or does not produce exactly that many bytes.
pub(crate) fn decompress(input: &[u8], expected: usize) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(expected);
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            // A literal run of ctrl + 1 bytes.
            let run = input.get(ip..ip + ctrl + 1)?;
            if out.len() + run.len() > expected {
                return None;
            }
            out.extend_from_slice(run);
            ip += ctrl + 1;
        } else {
            // A back-reference: length (3 bits, extended by a byte at 7) and offset.
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input.get(ip)? as usize;
                ip += 1;
            }
            let low = *input.get(ip)? as usize;
            ip += 1;
            let back = ((ctrl & 0x1f) << 8) + low + 1;
            let len = len + 2;
            if back > out.len() || out.len() + len > expected {
                return None;
            }
            let from = out.len() - back;
            // Byte by byte: the source may overlap what is being written.
            for k in 0..len {
                let b = out[from + k];
                out.push(b);
            }
        }
    }
    (out.len() == expected).then_some(out)
}

const HASH_BITS: u32 = 14;
const MAX_OFFSET: usize = 1 << 13;
const MAX_MATCH: usize = 7 + 255 + 2;

/// Compress with a one-entry-per-hash table of 3-byte prefixes (the liblzf scheme).
pub(crate) fn compress(input: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(input.len() / 2 + 16);
    let mut table = vec![usize::MAX; 1 << HASH_BITS];
    let mut literal_start = 0;
    let mut ip = 0;
    while ip + 2 < input.len() {
        let key = u32::from_le_bytes([input[ip], input[ip + 1], input[ip + 2], 0]);
        let h = (key.wrapping_mul(2_654_435_761) >> (32 - HASH_BITS)) as usize;
        let candidate = table[h];
        table[h] = ip;
        if candidate != usize::MAX
            && ip - candidate <= MAX_OFFSET
            && input[candidate..candidate + 3] == input[ip..ip + 3]
        {
            let max = MAX_MATCH.min(input.len() - ip);
            let mut len = 3;
            while len < max && input[candidate + len] == input[ip + len] {
                len += 1;
            }
            emit_literals(&mut out, &input[literal_start..ip]);
            let offset = ip - candidate - 1;
            let code = len - 2;
            if code < 7 {
                out.push(((code << 5) | (offset >> 8)) as u8);
            } else {
                out.push(((7 << 5) | (offset >> 8)) as u8);
                out.push((code - 7) as u8);
            }
            out.push((offset & 0xff) as u8);
            ip += len;
            literal_start = ip;
        } else {
            ip += 1;
        }
    }
    emit_literals(&mut out, &input[literal_start..]);
    out
}

fn emit_literals(out: &mut Vec<u8>, mut bytes: &[u8]) {
    while !bytes.is_empty() {
        let n = bytes.len().min(32);
        out.push((n - 1) as u8);
        out.extend_from_slice(&bytes[..n]);
        bytes = &bytes[n..];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_repetitive_and_random_data() {
        let mut data: Vec<u8> = (0..5000u32)
            .flat_map(|i| ((i / 7) as f32).to_le_bytes())
            .collect();
        data.extend((0..3000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
        data.extend(std::iter::repeat_n(0u8, 2000));
        let packed = compress(&data);
        assert!(packed.len() < data.len());
        assert_eq!(decompress(&packed, data.len()).unwrap(), data);
    }

    #[test]
    fn decodes_a_hand_made_overlapping_back_reference() {
        // "ab" literal, then a back-reference of length 6 at offset 2: "abababab".
        let packed = [1, b'a', b'b', (4 << 5), 1];
        assert_eq!(decompress(&packed, 8).unwrap(), b"abababab");
    }

    #[test]
    fn rejects_corrupt_input() {
        assert!(decompress(&[5, 1, 2], 6).is_none()); // literal run past the end
        assert!(decompress(&[(1 << 5), 10], 3).is_none()); // reference before the start
        assert!(decompress(&[0, 1], 2).is_none()); // too short an output
        assert!(decompress(&[0, 1, 0, 2], 1).is_none()); // too long an output
        assert!(decompress(&[0xe0], 10).is_none()); // missing length/offset bytes
    }
}
