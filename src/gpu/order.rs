//! The order in which a batch's instances occupy the lanes of a dispatch (load balance).
//!
//! On llvmpipe (and on a GPU's SIMD units) the lanes of one SIMD group run in lockstep, so a
//! group costs as much as its slowest lane: lanes with similar work go together (sorted by a
//! work estimate). And llvmpipe behaves as if it handed each of its threads a contiguous range
//! of workgroups, so sorted workgroups are then spread over the dispatch (bit-reversed order),
//! giving every contiguous range a like mix of cheap and costly ones. Measured on bench.toml
//! (2 cores, whole runs): in instance order 4.4 s, sorted only 3.6 s, sorted and spread
//! 2.2-2.4 s.
//! Rows go back in instance order; every lane integrates independently of the others, so the
//! order changes no result.

/// Lane order for instances with the given work keys: `order[lane]` = index into `keys`.
pub fn lanes(keys: &[f64], block: usize) -> Vec<usize> {
    let mut sorted: Vec<usize> = (0..keys.len()).collect();
    sorted.sort_by(|&a, &b| keys[a].total_cmp(&keys[b]));
    let block = block.max(1);
    let blocks: Vec<&[usize]> = sorted.chunks(block).collect();
    let bits = blocks.len().next_power_of_two().trailing_zeros();
    let mut spread: Vec<usize> = (0..blocks.len()).collect();
    spread.sort_by_key(|&i| reverse(i, bits));
    spread
        .iter()
        .flat_map(|&b| blocks[b].iter().copied())
        .collect()
}

/// The low `bits` bits of i in reverse order.
fn reverse(i: usize, bits: u32) -> usize {
    if bits == 0 {
        0
    } else {
        i.reverse_bits() >> (usize::BITS - bits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_are_a_permutation_sorted_within_blocks_and_spread() {
        for n in [0usize, 1, 7, 64, 100, 1000, 8192] {
            let keys: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1009) as f64).collect();
            let order = lanes(&keys, 64);
            let mut seen = order.clone();
            seen.sort_unstable();
            assert_eq!(seen, (0..n).collect::<Vec<_>>(), "n = {n}");
            // Within a block the keys rise.
            for b in order.chunks(64) {
                assert!(b.windows(2).all(|w| keys[w[0]] <= keys[w[1]]));
            }
            // Both halves of the dispatch get a like share of the work: they differ by no
            // more than the costliest block (a sorted dispatch: by about half of all).
            if n >= 1000 {
                let sum = |r: &[usize]| r.iter().map(|&i| keys[i]).sum::<f64>();
                let top = order.chunks(64).map(sum).fold(0.0, f64::max);
                let (a, b) = order.split_at(n / 2);
                let gap = (sum(a) - sum(b)).abs();
                assert!(
                    gap <= top,
                    "n = {n}: halves {} and {}, block {top}",
                    sum(a),
                    sum(b)
                );
            }
        }
    }
}
