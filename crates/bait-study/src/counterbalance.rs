//! Counterbalanced condition orders (paper §VI: "the presentation order was fully
//! counter-balanced").
//!
//! With n conditions and n! no larger than a limit, every permutation is used equally: they
//! are listed in lexicographic order of the condition indices and participant number k
//! (0-based, in order of registration) gets permutation k mod n!. Above the limit a balanced
//! Latin square (Williams design: n rows for even n, 2n for odd n; every condition appears
//! once in every position and directly follows every other equally often) is used the same
//! way, row k mod rows.

/// Orders of condition indices, one per row, assigned in turn by participant number.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Counterbalance {
    rows: Vec<Vec<usize>>,
    latin_square: bool,
}

impl Counterbalance {
    /// The design for `n` conditions: all permutations when n! ≤ `max_permutations`,
    /// otherwise a balanced Latin square.
    pub fn new(n: usize, max_permutations: usize) -> Self {
        let fits = (1..=n)
            .try_fold(1usize, |acc, k| acc.checked_mul(k))
            .is_some_and(|f| f <= max_permutations);
        if fits {
            Self {
                rows: permutations(n),
                latin_square: false,
            }
        } else {
            Self {
                rows: williams(n),
                latin_square: true,
            }
        }
    }

    /// The order of participant `number` (0-based).
    pub fn order(&self, number: usize) -> &[usize] {
        &self.rows[number % self.rows.len()]
    }

    /// Every row of the design.
    pub fn rows(&self) -> &[Vec<usize>] {
        &self.rows
    }

    /// The design is a balanced Latin square (not every permutation).
    pub fn is_latin_square(&self) -> bool {
        self.latin_square
    }
}

/// All permutations of 0..n in lexicographic order.
fn permutations(n: usize) -> Vec<Vec<usize>> {
    let mut current: Vec<usize> = (0..n).collect();
    let mut out = vec![current.clone()];
    // Next lexicographic permutation (Narayana Pandita).
    loop {
        let Some(i) = (1..n).rev().find(|&i| current[i - 1] < current[i]) else {
            return out;
        };
        let j = (i..n).rev().find(|&j| current[j] > current[i - 1]).unwrap_or(i);
        current.swap(i - 1, j);
        current[i..].reverse();
        out.push(current.clone());
    }
}

/// Williams' balanced Latin square: first row 0, 1, n−1, 2, n−2, …; row r adds r (mod n);
/// for odd n the mirrored rows are appended.
fn williams(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return vec![Vec::new()];
    }
    let mut first = Vec::with_capacity(n);
    let (mut lo, mut hi) = (0usize, n);
    for k in 0..n {
        if k % 2 == 0 {
            first.push(lo);
            lo += 1;
        } else {
            hi -= 1;
            first.push(hi);
        }
    }
    let mut rows: Vec<Vec<usize>> = (0..n)
        .map(|r| first.iter().map(|&c| (c + r) % n).collect())
        .collect();
    if n % 2 == 1 {
        let mirrored: Vec<Vec<usize>> = rows.iter().map(|r| r.iter().rev().copied().collect()).collect();
        rows.extend(mirrored);
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::{HashMap, HashSet};

    #[test]
    fn three_conditions_use_every_permutation_equally_in_turn() {
        let cb = Counterbalance::new(3, 24);
        assert!(!cb.is_latin_square());
        assert_eq!(cb.rows().len(), 6);
        let distinct: HashSet<&Vec<usize>> = cb.rows().iter().collect();
        assert_eq!(distinct.len(), 6);
        let mut uses: HashMap<Vec<usize>, usize> = HashMap::new();
        for k in 0..30 {
            *uses.entry(cb.order(k).to_vec()).or_default() += 1;
        }
        assert_eq!(uses.len(), 6);
        assert!(uses.values().all(|&u| u == 5), "{uses:?}");
        assert_eq!(cb.order(0), &[0, 1, 2]);
        assert_eq!(cb.order(1), &[0, 2, 1]);
        assert_eq!(cb.order(6), cb.order(0));
    }

    fn is_balanced_latin_square(rows: &[Vec<usize>], n: usize) -> bool {
        // Every condition equally often in every position …
        let positions = (0..n).all(|p| {
            let mut count = vec![0; n];
            rows.iter().for_each(|r| count[r[p]] += 1);
            count.iter().all(|&c| c == rows.len() / n)
        });
        // … and every ordered pair (a directly before b, a ≠ b) equally often.
        let mut pairs: HashMap<(usize, usize), usize> = HashMap::new();
        for r in rows {
            for w in r.windows(2) {
                *pairs.entry((w[0], w[1])).or_default() += 1;
            }
        }
        positions && pairs.len() == n * (n - 1) && pairs.values().collect::<HashSet<_>>().len() == 1
    }

    #[test]
    fn many_conditions_use_a_balanced_latin_square() {
        for n in [4, 5, 6, 7] {
            let cb = Counterbalance::new(n, 6);
            assert!(cb.is_latin_square());
            assert_eq!(cb.rows().len(), if n % 2 == 0 { n } else { 2 * n });
            assert!(is_balanced_latin_square(cb.rows(), n), "n = {n}: {:?}", cb.rows());
        }
        // A plain cyclic square is not balanced: the check can fail.
        let cyclic: Vec<Vec<usize>> = (0..4).map(|r| (0..4).map(|c| (c + r) % 4).collect()).collect();
        assert!(!is_balanced_latin_square(&cyclic, 4));
    }
}
