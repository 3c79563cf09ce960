//! The robot's way through the treatment nodes (book §6.2.4; spec planning §2.8): at each
//! node a set of configuration classes (shoulder, elbow, wrist) with their IK solutions;
//! a dynamic programme (Viterbi) picks one class per node so that the number of class
//! changes, plus a small joint-distance term, is least over the valid transitions.

/// One node's choice: its class (an id) and the joint configuration of that class there.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// The configuration class (e.g. a bit per flag: shoulder, elbow, wrist).
    pub class: u8,
    /// The IK solution (rad).
    pub q: Vec<f64>,
}

/// The chosen way: a choice index per node (None for a node skipped because nothing
/// reached it), and the cost.
#[derive(Clone, Debug, PartialEq)]
pub struct Route {
    /// Per node, the index into its choices.
    pub picks: Vec<Option<usize>>,
    /// Class changes plus λ × the joint distance.
    pub cost: f64,
    /// Class changes along the way.
    pub changes: usize,
}

/// The least-cost route through `nodes` in order. `valid(j, a, k, b)` says whether the
/// move from choice `a` of node j to choice `b` of node k (the next node reached) is free
/// of collisions and occlusions; `lambda` weighs the joint distance (rad) against a class change. Nodes with
/// no choice, or that no valid move reaches, are skipped (their pick is None) and the route
/// continues from the last node reached. None if no node has a choice.
pub fn plan_route(
    nodes: &[Vec<Choice>],
    lambda: f64,
    valid: impl Fn(usize, usize, usize, usize) -> bool,
) -> Option<Route> {
    // Per node reached: (cost, back-pointer (node, choice)) per choice.
    type Cell = Option<(f64, Option<(usize, usize)>)>;
    let mut table: Vec<Vec<Cell>> = Vec::with_capacity(nodes.len());
    let mut last: Option<usize> = None;
    for (k, choices) in nodes.iter().enumerate() {
        let mut row: Vec<Cell> = vec![None; choices.len()];
        match last {
            None => {
                for cell in row.iter_mut() {
                    *cell = Some((0.0, None));
                }
            }
            Some(prev) => {
                for (b, cb) in choices.iter().enumerate() {
                    for (a, ca) in nodes[prev].iter().enumerate() {
                        let Some((cost, _)) = table[prev][a] else {
                            continue;
                        };
                        if !valid(prev, a, k, b) {
                            continue;
                        }
                        let dist: f64 =
                            ca.q.iter()
                                .zip(&cb.q)
                                .map(|(x, y)| (x - y).powi(2))
                                .sum::<f64>()
                                .sqrt();
                        let c = cost + f64::from(u8::from(ca.class != cb.class)) + lambda * dist;
                        if row[b].is_none_or(|(best, _)| c < best) {
                            row[b] = Some((c, Some((prev, a))));
                        }
                    }
                }
            }
        }
        if row.iter().any(Option::is_some) {
            last = Some(k);
        }
        table.push(row);
    }
    let end = last?;
    let (mut at, mut cost) = (None, f64::INFINITY);
    for (b, cell) in table[end].iter().enumerate() {
        if let Some((c, _)) = cell
            && *c < cost
        {
            (at, cost) = (Some((end, b)), *c);
        }
    }
    let mut picks = vec![None; nodes.len()];
    let mut changes = 0;
    while let Some((k, b)) = at {
        picks[k] = Some(b);
        at = table[k][b].and_then(|(_, back)| back);
        if let Some((pk, pb)) = at
            && nodes[pk][pb].class != nodes[k][b].class
        {
            changes += 1;
        }
    }
    Some(Route {
        picks,
        cost,
        changes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: u8 = 0;
    const B: u8 = 1;

    fn node(classes: &[u8]) -> Vec<Choice> {
        classes
            .iter()
            .map(|&class| Choice {
                class,
                q: vec![0.0],
            })
            .collect()
    }

    fn classes(nodes: &[Vec<Choice>], r: &Route) -> Vec<u8> {
        r.picks
            .iter()
            .enumerate()
            .filter_map(|(k, p)| p.map(|b| nodes[k][b].class))
            .collect()
    }

    /// TV-19: N1 {A, B}, N2 {A}, N3 {A, B}, N4 {B}, N5 {A, B}: one change at least; with
    /// A → B between N3 and N4 colliding, still one, made between N2 and N3.
    #[test]
    fn tv_19_the_route_makes_the_fewest_configuration_changes() {
        let nodes = vec![
            node(&[A, B]),
            node(&[A]),
            node(&[A, B]),
            node(&[B]),
            node(&[A, B]),
        ];
        let r = plan_route(&nodes, 0.0, |_, _, _, _| true).unwrap();
        assert_eq!((r.cost, r.changes), (1.0, 1));
        let c = classes(&nodes, &r);
        assert!(c == [A, A, A, B, B] || c == [A, A, B, B, B], "{c:?}");
        // N4 (index 3) reached from N3's A (choice 0) is colliding.
        let r = plan_route(&nodes, 0.0, |j, a, k, _| !(j == 2 && k == 3 && a == 0)).unwrap();
        assert_eq!((r.cost, r.changes), (1.0, 1));
        assert_eq!(classes(&nodes, &r), [A, A, B, B, B]);
    }

    #[test]
    fn an_unreachable_node_is_skipped_and_the_joint_distance_breaks_ties() {
        let mut nodes = vec![node(&[A]), Vec::new(), node(&[A])];
        let r = plan_route(&nodes, 0.0, |_, _, _, _| true).unwrap();
        assert_eq!(r.picks, vec![Some(0), None, Some(0)]);
        // Two A choices at the last node: the nearer one in joint space wins.
        nodes[2] = vec![
            Choice {
                class: A,
                q: vec![1.0],
            },
            Choice {
                class: A,
                q: vec![0.1],
            },
        ];
        let r = plan_route(&nodes, 1e-3, |_, _, _, _| true).unwrap();
        assert_eq!(r.picks[2], Some(1));
        assert!((r.cost - 1e-4).abs() < 1e-12);
        assert!(plan_route(&[Vec::new()], 0.0, |_, _, _, _| true).is_none());
    }
}
