//! A static k-d tree over 3-D points for the two queries matching needs: every point within
//! a radius (spin-image support) and the nearest point within a radius (ICP, overlap).
//!
//! Written here rather than taken from a crate because of the second query: most ICP and
//! verification queries are far from any point (the unseen side of a model, a wrong
//! hypothesis, clutter), and a bounded search with a bounding box per node discards those
//! in a few steps, where an unbounded nearest-neighbour search that prunes on one axis at a
//! time visits much of the tree (kiddo 5's `nearest_one`: 7 µs for a query 2 m from a
//! 3800-point cloud, against 0.5 µs for one on it).

use nalgebra::Point3;

/// Points per leaf: small enough to scan, large enough to keep the tree shallow.
const LEAF: usize = 16;

#[derive(Debug, Clone)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// The node's points are `points[start..end]`.
    start: u32,
    end: u32,
    /// Child node indices; 0 for a leaf (the root is never a child).
    children: [u32; 2],
}

#[derive(Debug, Clone)]
pub(crate) struct KdTree {
    points: Vec<[f32; 3]>,
    /// The caller's index of each of `points`.
    items: Vec<u32>,
    nodes: Vec<Node>,
}

impl KdTree {
    pub fn new(points: &[Point3<f32>]) -> Self {
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        let mut nodes = Vec::new();
        if !points.is_empty() {
            build(points, &mut order, 0, &mut nodes);
        }
        Self {
            points: order
                .iter()
                .map(|&i| points[i as usize].coords.into())
                .collect(),
            items: order,
            nodes,
        }
    }

    /// Every point within `radius` of `p`, passed to `visit` with its squared distance.
    pub fn within(&self, p: &Point3<f32>, radius: f32, mut visit: impl FnMut(u32, f32)) {
        self.search(p, radius * radius, |i, d2, _| visit(i, d2));
    }

    /// The nearest point no farther than `radius` from `p`, and its distance.
    pub fn nearest(&self, p: &Point3<f32>, radius: f32) -> Option<(u32, f32)> {
        let mut best = None;
        self.search(p, radius * radius, |i, d2, limit| {
            best = Some((i, d2.sqrt()));
            *limit = d2;
        });
        best
    }

    /// Depth-first, nearer child first, over the nodes whose box is within `limit`
    /// (squared) of `p`; each point within `limit` goes to `visit`, which may lower it.
    fn search(&self, p: &Point3<f32>, mut limit: f32, mut visit: impl FnMut(u32, f32, &mut f32)) {
        if self.nodes.is_empty() {
            return;
        }
        let q = [p.x, p.y, p.z];
        // The tree halves by count, so over < 2³² points it is < 32 levels deep, and each
        // level leaves at most one node waiting.
        let mut stack = [0u32; 64];
        let mut depth = 1;
        while depth > 0 {
            depth -= 1;
            let node = &self.nodes[stack[depth] as usize];
            if box_distance2(node, &q) > limit {
                continue;
            }
            if node.children[0] == 0 {
                for k in node.start as usize..node.end as usize {
                    let x = &self.points[k];
                    let d2 = (x[0] - q[0]).powi(2) + (x[1] - q[1]).powi(2) + (x[2] - q[2]).powi(2);
                    if d2 <= limit {
                        visit(self.items[k], d2, &mut limit);
                    }
                }
                continue;
            }
            let [a, b] = node.children;
            let nearer_a = box_distance2(&self.nodes[a as usize], &q)
                <= box_distance2(&self.nodes[b as usize], &q);
            let (near, far) = if nearer_a { (a, b) } else { (b, a) };
            stack[depth] = far;
            stack[depth + 1] = near;
            depth += 2;
        }
    }
}

fn box_distance2(node: &Node, q: &[f32; 3]) -> f32 {
    (0..3)
        .map(|k| (node.lo[k] - q[k]).max(q[k] - node.hi[k]).max(0.0).powi(2))
        .sum()
}

/// Builds the node over `order[..]` (whose first element is at `offset` in the whole
/// order) and its subtree; returns its index.
fn build(points: &[Point3<f32>], order: &mut [u32], offset: usize, nodes: &mut Vec<Node>) -> u32 {
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for &i in order.iter() {
        let p = &points[i as usize];
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let index = nodes.len() as u32;
    nodes.push(Node {
        lo,
        hi,
        start: offset as u32,
        end: (offset + order.len()) as u32,
        children: [0, 0],
    });
    if order.len() > LEAF {
        // Split the widest extent at the median: halves by count, so even coincident
        // points give a balanced tree.
        let axis = (0..3)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &b| {
            points[a as usize][axis].total_cmp(&points[b as usize][axis])
        });
        let (left, right) = order.split_at_mut(mid);
        let a = build(points, left, offset, nodes);
        let b = build(points, right, offset + mid, nodes);
        nodes[index as usize].children = [a, b];
    }
    index
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn points() -> impl Strategy<Value = Vec<Point3<f32>>> {
        // Coordinates on a coarse lattice so that duplicates and coplanar runs are common.
        prop::collection::vec((0i32..8, 0i32..8, 0i32..3), 0..200).prop_map(|v| {
            v.into_iter()
                .map(|(x, y, z)| Point3::new(x as f32 * 0.1, y as f32 * 0.1, z as f32 * 0.1))
                .collect()
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 200,
            failure_persistence: None,
            rng_seed: prop::test_runner::RngSeed::Fixed(11),
            ..ProptestConfig::default()
        })]

        /// Both queries agree with brute force, duplicates and empty trees included.
        #[test]
        fn queries_match_brute_force(
            cloud in points(),
            q in (-0.2f32..1.0, -0.2f32..1.0, -0.2f32..0.5),
            radius in 0.0f32..0.5,
        ) {
            let tree = KdTree::new(&cloud);
            let q = Point3::new(q.0, q.1, q.2);
            let mut found = Vec::new();
            tree.within(&q, radius, |i, _| found.push(i));
            found.sort_unstable();
            let expected: Vec<u32> = (0..cloud.len() as u32)
                .filter(|&i| (cloud[i as usize] - q).norm_squared() <= radius * radius)
                .collect();
            prop_assert_eq!(&found, &expected);
            let nearest = tree.nearest(&q, radius).map(|(_, d)| d);
            let closest = expected
                .iter()
                .map(|&i| (cloud[i as usize] - q).norm())
                .fold(None, |m: Option<f32>, d| Some(m.map_or(d, |m| m.min(d))));
            prop_assert_eq!(nearest.is_some(), closest.is_some());
            if let (Some(a), Some(b)) = (nearest, closest) {
                // The tree compares squared distances summed in another order: 1e-6 m.
                prop_assert!((a - b).abs() < 1e-6, "{a} vs {b}");
            }
        }
    }
}
