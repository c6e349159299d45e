//! OpenEXR's lossless block codecs on bytes, as its file format defines
//! them: ZIP and ZIPS (zlib) and RLE (run lengths), both over the same
//! predictor (the bytes split into even and odd halves, each byte stored
//! as its difference from the one before plus 128), and their inverses.
//! The flat EXR writer deflates through it, and the deep EXR writer and
//! reader use all three, which the exr crate keeps to itself.

/// The predictor ZIP and RLE compress: even bytes, then odd bytes, each as
/// its difference from the one before plus 128.
pub(crate) fn predict(raw: &[u8]) -> Vec<u8> {
    if raw.is_empty() {
        return Vec::new();
    }
    let mut split = vec![0u8; raw.len()];
    let (even, odd) = split.split_at_mut(raw.len().div_ceil(2));
    for (pair, (e, o)) in raw.chunks_exact(2).zip(even.iter_mut().zip(odd.iter_mut())) {
        *e = pair[0];
        *o = pair[1];
    }
    if raw.len() % 2 == 1 {
        even[even.len() - 1] = raw[raw.len() - 1];
    }
    // Each byte against its neighbour in `split`, so the loop has no carried
    // dependency and vectorises.
    let mut predicted = split.clone();
    for ((out, current), previous) in predicted.iter_mut().skip(1).zip(&split[1..]).zip(&split) {
        *out = current.wrapping_sub(*previous).wrapping_add(128);
    }
    predicted
}

/// The bytes `predict` was given.
pub(crate) fn unpredict(predicted: &[u8]) -> Vec<u8> {
    let mut split = predicted.to_vec();
    for i in 1..split.len() {
        split[i] = split[i].wrapping_add(split[i - 1]).wrapping_sub(128);
    }
    let half = split.len().div_ceil(2);
    let (even, odd) = split.split_at(half);
    let mut raw = Vec::with_capacity(split.len());
    for (i, byte) in even.iter().enumerate() {
        raw.push(*byte);
        raw.extend(odd.get(i));
    }
    raw
}

/// ZIP's (and ZIPS's) block: the predicted bytes deflated at level 1,
/// which on vkmarch's data is 2.3 times faster than the exr crate's level 4
/// for 3% more bytes.
pub(crate) fn zip(raw: &[u8]) -> Vec<u8> {
    miniz_oxide::deflate::compress_to_vec_zlib(&predict(raw), 1)
}

/// The `size` bytes a ZIP block holds; `None` if it does not inflate to
/// exactly that many.
pub(crate) fn unzip(packed: &[u8], size: usize) -> Option<Vec<u8>> {
    let predicted = miniz_oxide::inflate::decompress_to_vec_zlib_with_limit(packed, size).ok()?;
    (predicted.len() == size).then(|| unpredict(&predicted))
}

/// Shortest run RLE stores as a run; longer ones are split at 128 bytes,
/// and literal stretches at 127, as a signed count byte holds them.
const MIN_RUN: usize = 3;
const MAX_RUN: usize = 128;
const MAX_LITERALS: usize = 127;

/// RLE's block: the predicted bytes as runs (a count byte n >= 0 and a
/// byte repeated n + 1 times) and literal stretches (a count byte -n and n
/// bytes).
pub(crate) fn rle(raw: &[u8]) -> Vec<u8> {
    let data = predict(raw);
    let mut out = Vec::with_capacity(data.len() / 2);
    let run_at = |i: usize| {
        let byte = data[i];
        data[i..]
            .iter()
            .take(MAX_RUN)
            .take_while(|b| **b == byte)
            .count()
    };
    let mut i = 0;
    while i < data.len() {
        let run = run_at(i);
        if run >= MIN_RUN {
            out.push((run - 1) as u8);
            out.push(data[i]);
            i += run;
            continue;
        }
        let start = i;
        while i < data.len() && i - start < MAX_LITERALS && run_at(i) < MIN_RUN {
            i += 1;
        }
        out.push((-((i - start) as i32)) as u8);
        out.extend_from_slice(&data[start..i]);
    }
    out
}

/// The `size` bytes an RLE block holds; `None` if it does not expand to
/// exactly that many.
pub(crate) fn unrle(packed: &[u8], size: usize) -> Option<Vec<u8>> {
    let mut data = Vec::with_capacity(size.min(packed.len().saturating_mul(MAX_RUN)));
    let mut rest = packed;
    while let Some((&count, tail)) = rest.split_first() {
        let count = count as i8;
        if count < 0 {
            let n = usize::from(count.unsigned_abs());
            let literal = tail.get(..n)?;
            data.extend_from_slice(literal);
            rest = &tail[n..];
        } else {
            let (&byte, tail) = tail.split_first()?;
            data.resize(data.len() + count as usize + 1, byte);
            rest = tail;
        }
        if data.len() > size {
            return None;
        }
    }
    (data.len() == size).then(|| unpredict(&data))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> Vec<Vec<u8>> {
        let mut noisy = Vec::new();
        let mut state = 12345u32;
        for _ in 0..1001 {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
            noisy.push((state >> 16) as u8);
        }
        let floats: Vec<u8> = (0..700)
            .flat_map(|i| (i as f32 * 0.25).to_le_bytes())
            .collect();
        vec![
            Vec::new(),
            vec![7],
            vec![0; 1000],
            vec![1, 2],
            (0..=255).collect(),
            noisy,
            floats,
            [vec![9; 300], vec![1, 2, 3], vec![4; 2], vec![5; 129]].concat(),
        ]
    }

    #[test]
    fn the_predictor_round_trips_and_keeps_the_first_byte() {
        for raw in samples() {
            assert_eq!(unpredict(&predict(&raw)), raw);
        }
        // [a, b, c] splits into [a, c] and [b]: a, c - a + 128, b - c + 128.
        assert_eq!(predict(&[10, 20, 15]), vec![10, 133, 133]);
    }

    #[test]
    fn zip_and_rle_round_trip_and_refuse_the_wrong_size() {
        for raw in samples() {
            let zipped = zip(&raw);
            assert_eq!(unzip(&zipped, raw.len()), Some(raw.clone()));
            assert_eq!(unzip(&zipped, raw.len() + 1), None);
            let runs = rle(&raw);
            assert_eq!(unrle(&runs, raw.len()), Some(raw.clone()));
            assert_eq!(unrle(&runs, raw.len() + 1), None);
            if !raw.is_empty() {
                assert_eq!(unrle(&runs, raw.len() - 1), None);
            }
        }
        // Long runs shrink to a few bytes: 1000 zeros predict to one 0 and
        // 999 bytes of 128, runs of at most 128.
        assert!(rle(&[0; 1000]).len() <= 2 * 9);
        assert_eq!(unrle(&[0x05], 6), None, "a run with no byte");
        assert_eq!(unrle(&[0xfd, 1], 3), None, "a literal cut short");
    }
}
