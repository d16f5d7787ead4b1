//! The finger's transit around the slider: the outline grown by the finger's radius and a
//! margin, the visibility graph of its vertices, shortest paths on it, and the escape of a
//! finger that is inside the clearance.
//!
//! Visibility is checked against a slightly smaller grown outline (the finger lags its
//! reference a little at corners), and a segment from the finger's own position against a
//! smaller one still (the finger may start between the two).

use super::geometry::PushGeometry;
use super::poly::{all_pairs, inside, offset, segment_enters, V2};

/// The grown outlines and the lengths precomputed on them.
#[derive(Debug, Clone, Default)]
pub(super) struct Graph {
    /// The outline grown by `r_f + margin`: the graph's nodes.
    pub(super) nodes: Vec<V2>,
    /// Grown by `r_f + 0.6 margin`: what segments between nodes and contacts may not enter.
    check: Vec<V2>,
    /// Grown by `r_f + 0.3 margin`: what a segment from the finger may not enter.
    escape: Vec<V2>,
    /// `n × n`: the length of each visible node-to-node segment, else infinite.
    node_dist: Vec<f64>,
    /// `n × n`: shortest node-to-node lengths.
    node_all: Vec<f64>,
    /// `m × n`: the length from each contact's pre-contact point to each visible node.
    pre_node_len: Vec<f64>,
    /// `m × m`: the transit length between the pre-contact points of two contacts.
    pub(super) contact_transit: Vec<f64>,
}

/// Scratch space of the transit queries, sized once.
#[derive(Debug, Clone, Default)]
pub(super) struct Scratch {
    d: Vec<f64>,
    h: Vec<f64>,
    w: Vec<f64>,
    dist: Vec<f64>,
    prev: Vec<usize>,
    done: Vec<bool>,
}

impl Scratch {
    /// Scratch for a graph of `n` nodes.
    pub(super) fn with_nodes(n: usize) -> Self {
        let big = n + 2;
        Self {
            d: Vec::with_capacity(n * n),
            h: Vec::with_capacity(n),
            w: Vec::with_capacity(big * big),
            dist: Vec::with_capacity(big),
            prev: Vec::with_capacity(big),
            done: Vec::with_capacity(big),
        }
    }
}

impl Graph {
    pub(super) fn build(g: &PushGeometry) -> Self {
        let (st, l) = (g.settings, g.size);
        let d = g.radius + st.margin * l;
        let nodes = offset(&g.vertices, d);
        let check = offset(&g.vertices, d - 0.4 * st.margin * l);
        let escape = offset(&g.vertices, d - 0.7 * st.margin * l);
        let (n, m) = (nodes.len(), g.c_pre.len());
        let mut node_dist = vec![f64::INFINITY; n * n];
        for i in 0..n {
            node_dist[i * n + i] = 0.0;
            for j in i + 1..n {
                if !segment_enters(nodes[i], nodes[j], &check) {
                    let w = (nodes[i] - nodes[j]).norm();
                    node_dist[i * n + j] = w;
                    node_dist[j * n + i] = w;
                }
            }
        }
        let mut node_all = node_dist.clone();
        all_pairs(&mut node_all, n);
        let mut pre_node_len = vec![f64::INFINITY; m * n];
        for c in 0..m {
            for i in 0..n {
                if !segment_enters(g.c_pre[c], nodes[i], &check) {
                    pre_node_len[c * n + i] = (g.c_pre[c] - nodes[i]).norm();
                }
            }
        }
        // Contact to node through the graph, then node to contact.
        let mut to_node = vec![f64::INFINITY; m * n];
        for c in 0..m {
            for j in 0..n {
                to_node[c * n + j] =
                    (0..n).map(|i| pre_node_len[c * n + i] + node_all[i * n + j]).fold(f64::INFINITY, f64::min);
            }
        }
        let mut contact_transit = vec![0.0; m * m];
        for a in 0..m {
            for b in 0..m {
                contact_transit[a * m + b] = if segment_enters(g.c_pre[a], g.c_pre[b], &check) {
                    (0..n).map(|j| to_node[a * n + j] + pre_node_len[b * n + j]).fold(f64::INFINITY, f64::min)
                } else {
                    (g.c_pre[a] - g.c_pre[b]).norm()
                };
            }
        }
        Self { nodes, check, escape, node_dist, node_all, pre_node_len, contact_transit }
    }
}

impl PushGeometry {
    /// The outline grown by the finger's radius and the margin (the transit graph's nodes).
    pub fn grown(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.graph.nodes.iter().map(|p| [p.x, p.y])
    }

    /// The transit lengths from `start` to every sampled contact's pre-contact point
    /// (outline frame), into `out`; `allowed` masks the graph's nodes (the finger's box).
    pub(super) fn transit_lengths(&self, start: V2, allowed: Option<&[bool]>, work: &mut Scratch, out: &mut Vec<f64>) {
        let gr = &self.graph;
        let n = gr.nodes.len();
        let ok = |i: usize| allowed.is_none_or(|a| a[i]);
        let full: &[f64] = match allowed {
            None => &gr.node_all,
            Some(a) => {
                work.d.clear();
                work.d.extend((0..n * n).map(|k| if a[k / n] && a[k % n] { gr.node_dist[k] } else { f64::INFINITY }));
                all_pairs(&mut work.d, n);
                &work.d
            }
        };
        // h[j]: the shortest way from the start to node j (through its first visible node).
        work.h.clear();
        work.h.resize(n, f64::INFINITY);
        for i in 0..n {
            if !ok(i) || segment_enters(start, gr.nodes[i], &gr.escape) {
                continue;
            }
            let s = (gr.nodes[i] - start).norm();
            for j in 0..n {
                let v = s + full[i * n + j];
                if v < work.h[j] {
                    work.h[j] = v;
                }
            }
        }
        out.clear();
        for (t, pre) in self.c_pre.iter().enumerate() {
            out.push(if segment_enters(start, *pre, &gr.escape) {
                (0..n).filter(|&j| ok(j)).map(|j| work.h[j] + gr.pre_node_len[t * n + j]).fold(f64::INFINITY, f64::min)
            } else {
                (pre - start).norm()
            });
        }
    }

    /// The finger's way (outline frame) from `start` to `target` around the slider, into
    /// `out` (its first point `start`, its last `target`): Dijkstra on the visibility graph.
    /// Straight when there is no way around (the finger's box cuts every one).
    pub(super) fn transit_path(
        &self,
        start: V2,
        target: V2,
        allowed: Option<&[bool]>,
        work: &mut Scratch,
        out: &mut Vec<V2>,
    ) {
        let gr = &self.graph;
        let n = gr.nodes.len();
        let big = n + 2;
        let pt = |i: usize| {
            if i < n {
                gr.nodes[i]
            } else if i == n {
                start
            } else {
                target
            }
        };
        let ok = |i: usize| i >= n || allowed.is_none_or(|a| a[i]);
        work.w.clear();
        work.w.resize(big * big, f64::INFINITY);
        for i in 0..big {
            for j in i + 1..big {
                if !(ok(i) && ok(j)) {
                    continue;
                }
                let len = if j < n {
                    gr.node_dist[i * n + j]
                } else {
                    let poly = if i == n || j == n { &gr.escape } else { &gr.check };
                    if segment_enters(pt(i), pt(j), poly) {
                        f64::INFINITY
                    } else {
                        (pt(i) - pt(j)).norm()
                    }
                };
                work.w[i * big + j] = len;
                work.w[j * big + i] = len;
            }
        }
        let (dist, prev, done) = (&mut work.dist, &mut work.prev, &mut work.done);
        dist.clear();
        dist.resize(big, f64::INFINITY);
        prev.clear();
        prev.resize(big, usize::MAX);
        done.clear();
        done.resize(big, false);
        dist[n] = 0.0;
        for _ in 0..big {
            let mut u = usize::MAX;
            for i in 0..big {
                if !done[i] && (u == usize::MAX || dist[i] < dist[u]) {
                    u = i;
                }
            }
            if !dist[u].is_finite() {
                break;
            }
            done[u] = true;
            if u == n + 1 {
                break;
            }
            for v in 0..big {
                let nd = dist[u] + work.w[u * big + v];
                if nd < dist[v] {
                    dist[v] = nd;
                    prev[v] = u;
                }
            }
        }
        out.clear();
        if !dist[n + 1].is_finite() {
            out.extend([start, target]);
            return;
        }
        let mut k = n + 1;
        while k != usize::MAX {
            out.push(pt(k));
            k = prev[k];
        }
        out.reverse();
    }

    /// Where the finger at `p` (outline frame) leaves the transit's clearance (away from the
    /// nearest point of the outline), or `None` if it is outside it already.
    pub(super) fn escape(&self, p: V2) -> Option<V2> {
        if !inside(p, &self.graph.escape) {
            return None;
        }
        let (clear, k, s) = self.clearance_of(p);
        let near = self.contact_point(k, s);
        let d = p - near;
        let dist = d.norm();
        let away = if dist > 1e-9 && clear > -self.radius { d / dist } else { self.normal_out[k] };
        let reach =
            (self.radius + self.settings.margin * self.size) / (std::f64::consts::PI / 8.0).cos() + 0.01 * self.size;
        Some(near + reach * away)
    }
}

#[cfg(test)]
mod tests {
    use super::super::settings::Settings;
    use super::*;

    const TEE: [[f64; 2]; 8] =
        [[-60., 0.], [60., 0.], [60., 30.], [15., 30.], [15., 120.], [-15., 120.], [-15., 30.], [-60., 30.]];

    #[test]
    fn a_transit_path_never_enters_the_grown_outline() {
        // From below the bar to every contact's standoff point, and from one standoff to the
        // others: every segment, sampled densely, stays outside the outline grown by the
        // finger's radius.
        let g = PushGeometry::new(&TEE, [0.0, 45.0], 3000f64.sqrt(), 15.0, 0.0, Settings::default()).unwrap();
        let (mut work, mut path, mut lengths) = (Scratch::default(), Vec::new(), Vec::new());
        let starts = [V2::new(0.0, -60.0), g.c_pre[0], g.c_pre[g.c_pre.len() / 2]];
        for start in starts {
            g.transit_lengths(start, None, &mut work, &mut lengths);
            for (t, target) in g.c_pre.iter().enumerate() {
                g.transit_path(start, *target, None, &mut work, &mut path);
                assert_eq!((path[0], *path.last().unwrap()), (start, *target));
                let len: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
                assert!((len - lengths[t]).abs() < 1e-9 * (1.0 + len), "{len} vs {}", lengths[t]);
                for w in path.windows(2) {
                    for i in 0..=50 {
                        let p = w[0] + (i as f64 / 50.0) * (w[1] - w[0]);
                        assert!(g.clearance_of(p).0 > 0.0, "{p} on the way to {target}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_finger_inside_the_clearance_escapes_along_the_nearest_normal() {
        let g = PushGeometry::new(&TEE, [0.0, 45.0], 3000f64.sqrt(), 15.0, 0.0, Settings::default()).unwrap();
        let p = V2::new(0.0, -16.0); // touching the bottom face
        let e = g.escape(p).unwrap();
        assert!((e.x - 0.0).abs() < 1e-9 && e.y < -15.0 - 0.06 * g.size);
        assert!(g.escape(V2::new(0.0, -60.0)).is_none());
    }
}
