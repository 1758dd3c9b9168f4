//! The edge of a refined two-axis map as polylines: marching squares over the finest lattice,
//! each fine cell whose corners' owners differ (in what the map refines on) crossed by segments
//! between the midpoints of its sides that join differing corners (three sides: each to the
//! cell's centre), the segments chained into curves.

use std::collections::HashMap;

/// Point on the half-lattice (twice the lattice index, so side midpoints are whole numbers).
type Half = (i64, i64);

/// The curves through the keys `key[i * cols + j]` of a `rows` × `cols` lattice, each a list of
/// half-lattice points (divide by 2 for fractional lattice indices).
pub fn curves(key: &[u32], rows: usize, cols: usize) -> Vec<Vec<Half>> {
    let at = |i: usize, j: usize| key[i * cols + j];
    let mut segments: Vec<(Half, Half)> = Vec::new();
    for i in 0..rows.saturating_sub(1) {
        for j in 0..cols.saturating_sub(1) {
            let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j), at(i + 1, j + 1));
            if a == b && a == c && a == d {
                continue;
            }
            let (i2, j2) = (2 * i as i64, 2 * j as i64);
            // Side midpoints where the two corners of the side differ, in a turn around the cell.
            let sides = [
                (a != b, (i2, j2 + 1)),
                (b != d, (i2 + 1, j2 + 2)),
                (c != d, (i2 + 2, j2 + 1)),
                (a != c, (i2 + 1, j2)),
            ];
            let cut: Vec<Half> = sides.iter().filter(|s| s.0).map(|s| s.1).collect();
            match cut.len() {
                2 => segments.push((cut[0], cut[1])),
                4 => {
                    // A saddle: the two diagonals alike; cut off the corners of one diagonal.
                    segments.push((cut[0], cut[3]));
                    segments.push((cut[1], cut[2]));
                }
                _ => {
                    let centre = (i2 + 1, j2 + 1);
                    segments.extend(cut.iter().map(|&p| (p, centre)));
                }
            }
        }
    }
    chain(&segments)
}

/// Join segments that share end points into curves: open ones from their ends first, then the
/// closed ones.
fn chain(segments: &[(Half, Half)]) -> Vec<Vec<Half>> {
    let mut at: HashMap<Half, Vec<usize>> = HashMap::new();
    for (k, &(p, q)) in segments.iter().enumerate() {
        at.entry(p).or_default().push(k);
        at.entry(q).or_default().push(k);
    }
    let mut used = vec![false; segments.len()];
    let mut out = Vec::new();
    let walk = |start: Half, used: &mut Vec<bool>| {
        let mut curve = vec![start];
        let mut here = start;
        while let Some(&k) = at[&here].iter().find(|&&k| !used[k]) {
            used[k] = true;
            let (p, q) = segments[k];
            here = if p == here { q } else { p };
            curve.push(here);
        }
        curve
    };
    let mut ends: Vec<Half> = at.iter().filter(|(_, v)| v.len() != 2).map(|(p, _)| *p).collect();
    ends.sort();
    for p in ends {
        while at[&p].iter().any(|&k| !used[k]) {
            out.push(walk(p, &mut used));
        }
    }
    for k in 0..segments.len() {
        if !used[k] {
            out.push(walk(segments[k].0, &mut used));
        }
    }
    out
}

/// A point on the half-lattice of three axes.
type Half3 = [i64; 3];

/// The surface between the points labelled `true` and those labelled `false` on an
/// `n[0]` × `n[1]` × `n[2]` lattice (`inside[(i * n[1] + j) * n[2] + k]`), as triangles of
/// half-lattice points: marching tetrahedra, every cube of the lattice cut into the six
/// tetrahedra around its main diagonal, each tetrahedron with both labels crossed by one
/// triangle (one corner apart) or two (two and two) through the midpoints of its edges that
/// join differing corners.
pub fn triangles(inside: &[bool], n: [usize; 3]) -> Vec<[Half3; 3]> {
    const TETRAHEDRA: [[usize; 4]; 6] =
        [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];
    let at = |i: usize, j: usize, k: usize| inside[(i * n[1] + j) * n[2] + k];
    let mut out = Vec::new();
    for i in 0..n[0].saturating_sub(1) {
        for j in 0..n[1].saturating_sub(1) {
            for k in 0..n[2].saturating_sub(1) {
                let corner = |v: usize| [i + (v & 1), j + ((v >> 1) & 1), k + ((v >> 2) & 1)];
                let label: Vec<bool> = (0..8)
                    .map(|v| {
                        let c = corner(v);
                        at(c[0], c[1], c[2])
                    })
                    .collect();
                if label.iter().all(|&l| l == label[0]) {
                    continue;
                }
                let mid = |a: usize, b: usize| -> Half3 {
                    let (p, q) = (corner(a), corner(b));
                    [0, 1, 2].map(|d| (p[d] + q[d]) as i64)
                };
                for t in TETRAHEDRA {
                    let (ins, outs): (Vec<usize>, Vec<usize>) = t.iter().partition(|&&v| label[v]);
                    match (ins.len(), outs.len()) {
                        (1, 3) | (3, 1) => {
                            let (lone, rest) =
                                if ins.len() == 1 { (ins[0], outs) } else { (outs[0], ins) };
                            out.push([mid(lone, rest[0]), mid(lone, rest[1]), mid(lone, rest[2])]);
                        }
                        (2, 2) => {
                            let (a, b, c, d) = (ins[0], ins[1], outs[0], outs[1]);
                            out.push([mid(a, c), mid(a, d), mid(b, d)]);
                            out.push([mid(a, c), mid(b, d), mid(b, c)]);
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight edge between two halves of a 3 × 4 lattice is one curve down the middle
    /// column of side midpoints; a single odd point is a closed curve around it.
    #[test]
    fn an_edge_is_one_curve_and_an_island_a_closed_one() {
        let key = [0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1];
        let c = curves(&key, 3, 4);
        assert_eq!(c.len(), 1);
        assert!(c[0].iter().all(|p| p.1 == 3), "{c:?}");
        assert_eq!(c[0].len(), 3);
        let mut island = vec![0; 25];
        island[12] = 1;
        let c = curves(&island, 5, 5);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].first(), c[0].last(), "closed: {c:?}");
        assert_eq!(c[0].len(), 5);
    }

    /// A flat interface between two halves of a 3 × 3 × 4 lattice is triangles in the plane
    /// of edge midpoints between them, covering it: 2 × 2 lattice squares, area 16 in
    /// half-lattice units, the triangles' sum.
    #[test]
    fn a_flat_interface_is_a_plane_of_triangles() {
        let n = [3, 3, 4];
        let inside: Vec<bool> = (0..36).map(|p| p % 4 >= 2).collect();
        let t = triangles(&inside, n);
        assert!(!t.is_empty());
        assert!(t.iter().all(|tr| tr.iter().all(|p| p[2] == 3)), "{t:?}");
        let area: f64 = t
            .iter()
            .map(|[a, b, c]| {
                let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]);
                0.5 * ((u[0] * v[1] - u[1] * v[0]) as f64).abs()
            })
            .sum();
        assert_eq!(area, 16.0);
    }
}
