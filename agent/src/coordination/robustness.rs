//! (r, s)-robustness of a communication graph (LeBlanc et al. 2013, Def. 14): the condition under
//! which W-MSR ([`super::resilient`]) with parameter f reaches consensus among the honest robots
//! whatever up to f faulty ones send — the graph must be (f+1, f+1)-robust.
//!
//! For a set S of robots, X_S^r are its members with at least r in-neighbours outside S. The
//! graph is (r, s)-robust when for every pair of nonempty disjoint sets S₁, S₂ at least one holds:
//! every member of S₁ is in X_{S₁}^r; every member of S₂ is in X_{S₂}^r; or
//! |X_{S₁}^r| + |X_{S₂}^r| ≥ s. Deciding it is coNP-complete; the check here enumerates the 3^N
//! ways to place each robot in S₁, S₂ or neither, with bit masks, for N up to [`MAX_ROBOTS`]
//! (3^12 ≈ 531 000 pairs, tens of milliseconds, once per graph), and says "unchecked" above.

/// The largest team whose robustness is checked exhaustively.
pub const MAX_ROBOTS: usize = 12;

/// What the check found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Robustness {
    /// The graph is (r, s)-robust.
    Holds,
    /// It is not: a pair of sets (robot indices) that violates the definition.
    Fails {
        /// S₁.
        s1: Vec<usize>,
        /// S₂.
        s2: Vec<usize>,
    },
    /// The team is larger than [`MAX_ROBOTS`]: not checked.
    Unchecked {
        /// Its size.
        robots: usize,
    },
}

/// Whether the graph with `weight(i, j) > 0` meaning "i hears j" (row i of the adjacency,
/// eq. ctrl_pr's a_ij) on `n` robots is (r, s)-robust.
pub fn robustness(
    n: usize,
    weight: impl Fn(usize, usize) -> f64,
    r: usize,
    s: usize,
) -> Robustness {
    if n > MAX_ROBOTS {
        return Robustness::Unchecked { robots: n };
    }
    // In-neighbour masks: bit j of hears[i] when i hears j.
    let hears: Vec<u32> = (0..n)
        .map(|i| (0..n).filter(|&j| j != i && weight(i, j) > 0.0).fold(0u32, |m, j| m | (1 << j)))
        .collect();
    let all: u32 = if n == 32 { u32::MAX } else { (1u32 << n) - 1 };
    // |X_S^r|, and whether it is all of S.
    let reachable = |set: u32| -> (u32, bool) {
        let mut x = 0;
        let mut members = set;
        while members != 0 {
            let i = members.trailing_zeros() as usize;
            members &= members - 1;
            if (hears[i] & !set).count_ones() as usize >= r {
                x += 1;
            }
        }
        (x, x == set.count_ones())
    };
    for s1 in 1..=all {
        let (x1, full1) = reachable(s1);
        if full1 {
            continue; // condition 1 holds for every S₂
        }
        // Every nonempty S₂ inside the complement of S₁.
        let rest = all & !s1;
        let mut s2 = rest;
        while s2 != 0 {
            let (x2, full2) = reachable(s2);
            if !full2 && (x1 + x2) < s as u32 {
                let members = |m: u32| (0..n).filter(|&i| m & (1 << i) != 0).collect();
                return Robustness::Fails { s1: members(s1), s2: members(s2) };
            }
            s2 = (s2 - 1) & rest;
        }
    }
    Robustness::Holds
}

#[cfg(test)]
mod tests {
    use super::*;

    fn complete(n: usize) -> impl Fn(usize, usize) -> f64 {
        move |i, j| if i != j && i < n && j < n { 1.0 } else { 0.0 }
    }

    #[test]
    fn complete_graphs_are_as_robust_as_the_theory_says() {
        // K_n is (⌈n/2⌉, ⌈n/2⌉)-robust... and no more in r: K_7 is (4, 4)- but not (5, 1)-robust.
        assert_eq!(robustness(7, complete(7), 2, 2), Robustness::Holds);
        assert_eq!(robustness(7, complete(7), 4, 4), Robustness::Holds);
        assert!(matches!(robustness(7, complete(7), 5, 1), Robustness::Fails { .. }));
        // Two robots (the paper's): (1, 1)-robust, but W-MSR with f = 1 needs (2, 2).
        assert_eq!(robustness(2, complete(2), 1, 1), Robustness::Holds);
        assert!(matches!(robustness(2, complete(2), 2, 2), Robustness::Fails { .. }));
    }

    #[test]
    fn a_path_is_1_robust_only_and_the_witness_is_real() {
        // 0 − 1 − 2 − 3 − 4, undirected.
        let path = |i: usize, j: usize| if i.abs_diff(j) == 1 { 1.0 } else { 0.0 };
        assert_eq!(robustness(5, path, 1, 1), Robustness::Holds);
        let Robustness::Fails { s1, s2 } = robustness(5, path, 2, 2) else {
            panic!("a path is not (2, 2)-robust")
        };
        assert!(!s1.is_empty() && !s2.is_empty() && s1.iter().all(|i| !s2.contains(i)));
    }

    #[test]
    fn a_disconnected_graph_is_not_even_1_robust_and_large_teams_are_unchecked() {
        let two_pairs = |i: usize, j: usize| if i / 2 == j / 2 && i != j { 1.0 } else { 0.0 };
        assert!(matches!(robustness(4, two_pairs, 1, 1), Robustness::Fails { .. }));
        assert_eq!(robustness(13, complete(13), 2, 2), Robustness::Unchecked { robots: 13 });
    }
}
