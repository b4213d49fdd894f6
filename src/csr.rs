//! Compressed rows: the values of `(row, value)` pairs grouped by row, each row's values in
//! the order the pairs came. The skeleton's incidence, the optimizer's vertex-to-hex adjacency
//! and the fidelity polish's wall are all built this way.

/// For `rows` rows, the row offsets (`rows + 1` of them) and the values of `pairs` in row
/// order: row `r`'s values are `values[offsets[r]..offsets[r + 1]]`. `pairs` is walked twice
/// (counting, then filling); every row index must be below `rows`.
pub(crate) fn csr<T: Copy + Default>(
    rows: usize,
    pairs: impl Iterator<Item = (usize, T)> + Clone,
) -> (Vec<u32>, Vec<T>) {
    let mut offsets = vec![0u32; rows + 1];
    for (r, _) in pairs.clone() {
        offsets[r + 1] += 1;
    }
    for r in 0..rows {
        offsets[r + 1] += offsets[r];
    }
    let mut next = offsets.clone();
    let mut values = vec![T::default(); offsets[rows] as usize];
    for (r, value) in pairs {
        values[next[r] as usize] = value;
        next[r] += 1;
    }
    (offsets, values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_keep_the_order_of_their_pairs_and_empty_rows_are_empty() {
        let pairs = [(2, 'a'), (0, 'b'), (2, 'c'), (0, 'd'), (3, 'e')];
        let (offsets, values) = csr(5, pairs.iter().copied());
        assert_eq!(offsets, [0, 2, 2, 4, 5, 5]);
        assert_eq!(values, ['b', 'd', 'a', 'c', 'e']);
        let (offsets, values) = csr(2, std::iter::empty::<(usize, u32)>());
        assert_eq!((offsets, values), (vec![0, 0, 0], vec![]));
    }
}
