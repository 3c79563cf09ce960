//! The book's k-d tree (Exercise 5.10; spec registration.md §4.3), kept for what it teaches:
//! the simplified tree (median splits on alternating axes, one point per leaf, the query
//! returns the leaf it descends to) is not a nearest-neighbour search, and the repair
//! (unwinding into the other child whenever the splitting plane is nearer than the best
//! distance so far, leaf buckets of up to 8) makes it exact. ICP itself uses `kiddo`.

use nalgebra::SVector;

/// Which search the tree answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Search {
    /// Ex. 5.10 as stated: descend to one leaf and return its point.
    Descend,
    /// The repaired search: exact, ties to the lower index.
    Exact,
}

enum Node {
    Leaf(Vec<usize>),
    Split {
        axis: usize,
        at: f64,
        left: Box<Node>,
        right: Box<Node>,
    },
}

/// A k-d tree over `D`-dimensional points, built by median splits on alternating axes.
pub struct BookKdTree<const D: usize> {
    points: Vec<SVector<f64, D>>,
    root: Node,
    search: Search,
}

impl<const D: usize> BookKdTree<D> {
    /// Builds the tree: the simplified one has single-point leaves, the repaired one
    /// buckets of up to 8. The points must be finite.
    pub fn new(points: Vec<SVector<f64, D>>, search: Search) -> BookKdTree<D> {
        let bucket = match search {
            Search::Descend => 1,
            Search::Exact => 8,
        };
        let idx: Vec<usize> = (0..points.len()).collect();
        let root = build(&points, idx, 0, bucket);
        BookKdTree {
            points,
            root,
            search,
        }
    }

    /// The nearest point's index and its distance (None for an empty tree). With
    /// [`Search::Descend`] this is the leaf the query falls into, not necessarily the
    /// nearest.
    pub fn nearest(&self, q: &SVector<f64, D>) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        self.visit(&self.root, q, &mut best);
        best.map(|(i, d2)| (i, d2.sqrt()))
    }

    fn visit(&self, node: &Node, q: &SVector<f64, D>, best: &mut Option<(usize, f64)>) {
        match node {
            Node::Leaf(ids) => {
                for &i in ids {
                    let d2 = (self.points[i] - q).norm_squared();
                    let better = match *best {
                        None => true,
                        Some((bi, bd)) => d2 < bd || (d2 == bd && i < bi),
                    };
                    if better {
                        *best = Some((i, d2));
                    }
                }
            }
            Node::Split {
                axis,
                at,
                left,
                right,
            } => {
                let gap = q[*axis] - at;
                let (near, far) = if gap < 0.0 {
                    (left, right)
                } else {
                    (right, left)
                };
                self.visit(near, q, best);
                if self.search == Search::Exact {
                    // The far side can hold a nearer point only if the plane is nearer
                    // than the best so far (equal: a tie with a lower index may be there).
                    if best.is_none_or(|(_, bd)| gap * gap <= bd) {
                        self.visit(far, q, best);
                    }
                }
            }
        }
    }
}

fn build<const D: usize>(
    points: &[SVector<f64, D>],
    mut idx: Vec<usize>,
    depth: usize,
    bucket: usize,
) -> Node {
    if idx.len() <= bucket {
        return Node::Leaf(idx);
    }
    let axis = depth % D;
    idx.sort_by(|&i, &j| points[i][axis].total_cmp(&points[j][axis]).then(i.cmp(&j)));
    let n = idx.len();
    // The median; for an even count the mean of the two middle values (Ex. 5.10).
    let at = if n % 2 == 1 {
        points[idx[n / 2]][axis]
    } else {
        0.5 * (points[idx[n / 2 - 1]][axis] + points[idx[n / 2]][axis])
    };
    // Left takes the values below the median, right the rest; equal values at the median
    // split by sorted position, so a run of equal coordinates still halves the set and
    // the invariant left ≤ at ≤ right holds.
    let right = idx.split_off(n / 2);
    Node::Split {
        axis,
        at,
        left: Box::new(build(points, idx, depth + 1, bucket)),
        right: Box::new(build(points, right, depth + 1, bucket)),
    }
}

/// Brute-force nearest neighbour, ties to the lower index.
pub fn brute_nearest<const D: usize>(
    points: &[SVector<f64, D>],
    q: &SVector<f64, D>,
) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for (i, p) in points.iter().enumerate() {
        let d2 = (p - q).norm_squared();
        if best.is_none_or(|(_, bd)| d2 < bd) {
            best = Some((i, d2));
        }
    }
    best.map(|(i, d2)| (i, d2.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};
    use rand::{RngExt, SeedableRng};

    #[test]
    fn tv_kd_1_the_simplified_tree_misses_the_nearest_point() {
        let b = vec![Vector2::new(4.0, 0.0), Vector2::new(6.0, 10.0)];
        let q = Vector2::new(5.5, 0.0);
        let (i, d) = BookKdTree::new(b.clone(), Search::Descend)
            .nearest(&q)
            .unwrap();
        assert_eq!(i, 1);
        assert!((d - 10.012492).abs() < 1e-6, "{d}");
        let (i, d) = BookKdTree::new(b, Search::Exact).nearest(&q).unwrap();
        assert_eq!(i, 0);
        assert!((d - 1.5).abs() < 1e-15);
    }

    fn agree<const D: usize>(seed: u64) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let p = |rng: &mut rand_chacha::ChaCha8Rng| {
            SVector::<f64, D>::from_fn(|_, _| rng.random::<f64>() * 100.0)
        };
        let mut pts: Vec<SVector<f64, D>> = (0..10_000).map(|_| p(&mut rng)).collect();
        // Duplicates and a run of equal coordinates, where ties and splits are delicate.
        for k in 0..50 {
            pts[5000 + k] = pts[k];
            pts[6000 + k][0] = 50.0;
        }
        let tree = BookKdTree::new(pts.clone(), Search::Exact);
        for k in 0..1000 {
            let q = if k < 50 { pts[k] } else { p(&mut rng) };
            assert_eq!(tree.nearest(&q), brute_nearest(&pts, &q), "query {k}");
        }
    }

    #[test]
    fn tv_kd_2_the_repaired_tree_equals_brute_force() {
        agree::<2>(1);
        agree::<3>(2);
        let empty: BookKdTree<3> = BookKdTree::new(Vec::new(), Search::Exact);
        assert_eq!(empty.nearest(&Vector3::zeros()), None);
    }
}
