//! Skeletons and demonstrations on the real Omniglot Latin drawings (all 520).
//!
//! Reads `$IOC_DATASETS/omniglot-latin`, else `../../../shared/datasets/omniglot-latin`
//! relative to this crate; skips with a note when the data is absent.

use std::path::{Path, PathBuf};

use ioc_core::StateSpace;

use domains_char::{
    Alphabet, CharDemo, CharProcess, Drawing, Skeleton, SkeletonParams, Step, StrokeMap,
    load_alphabet, skeletonize,
};

fn latin() -> Option<Alphabet> {
    let root = std::env::var_os("IOC_DATASETS").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
        PathBuf::from,
    );
    let dir = root.join("omniglot-latin");
    if !dir.is_dir() {
        eprintln!(
            "SKIPPED: {} not found (set IOC_DATASETS to the dataset root)",
            dir.display()
        );
        return None;
    }
    Some(load_alphabet(&dir).expect("the Latin set loads"))
}

fn point_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let l2 = d[0] * d[0] + d[1] * d[1];
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * d[0]).hypot(p[1] - a[1] - t * d[1])
}

/// Largest distance from a pen sample of stroke `k` to the edges of its own chain, and from
/// an edge midpoint to the samples of the strokes drawn over it.
fn geometric_gaps(d: &Drawing, s: &Skeleton, m: &StrokeMap) -> (f64, f64) {
    let pos = |v: u8| s.nodes()[usize::from(v)];
    let mut sample_gap = 0.0f64;
    let mut edge_gap = vec![f64::INFINITY; s.edges().len()];
    for (stroke, chain) in d.strokes.iter().zip(&m.strokes) {
        if chain.len() < 2 {
            continue;
        }
        let samples: Vec<[f64; 2]> = stroke.iter().map(|q| m.frame.map(q.x, q.y)).collect();
        for &q in &samples {
            let g = chain
                .windows(2)
                .map(|w| point_segment(q, pos(w[0]), pos(w[1])))
                .fold(f64::INFINITY, f64::min);
            sample_gap = sample_gap.max(g);
        }
        for w in chain.windows(2) {
            let e = s.edge_between(w[0], w[1]).expect("chain pairs are edges");
            let (a, b) = (pos(w[0]), pos(w[1]));
            let mid = [f64::midpoint(a[0], b[0]), f64::midpoint(a[1], b[1])];
            let g = samples
                .windows(2)
                .map(|p| point_segment(mid, p[0], p[1]))
                .fold(
                    (samples[0][0] - mid[0]).hypot(samples[0][1] - mid[1]),
                    f64::min,
                );
            edge_gap[e] = edge_gap[e].min(g);
        }
    }
    (sample_gap, edge_gap.into_iter().fold(0.0, f64::max))
}

#[test]
fn every_latin_drawing_gives_a_valid_skeleton_and_demonstration() {
    let Some(latin) = latin() else { return };
    assert_eq!(latin.drawings.len(), 520);
    assert_eq!(latin.characters().len(), 26);
    let params = SkeletonParams::default();
    let (mut worst_sample, mut worst_edge) = (0.0f64, 0.0f64);
    let mut k_edges = Vec::new();
    for a in &latin.drawings {
        let d = &a.drawing;
        let (s, m) = skeletonize(d, &params).unwrap_or_else(|e| panic!("{e}"));
        let name = d.path.display();
        // Deterministic.
        assert_eq!(
            skeletonize(d, &params).unwrap(),
            (s.clone(), m.clone()),
            "{name}"
        );
        assert!(s.edges().len() <= domains_char::MAX_EDGES);
        assert!(
            s.nodes().iter().flatten().all(|c| (0.0..=1.0).contains(c)),
            "{name}"
        );
        // Each stroke is a connected chain of edges, and the chains cover every edge.
        assert_eq!(m.strokes.len(), d.strokes.len(), "{name}");
        let mut covered = vec![false; s.edges().len()];
        for chain in &m.strokes {
            for w in chain.windows(2) {
                let e = s.edge_between(w[0], w[1]);
                assert!(e.is_some(), "{name}: {w:?} is not an edge");
                covered[e.unwrap()] = true;
            }
        }
        assert!(covered.iter().all(|&c| c), "{name}: an edge on no stroke");
        // Every node is on an edge.
        let mut on_edge = vec![false; s.nodes().len()];
        for &(x, y) in s.edges() {
            on_edge[usize::from(x)] = true;
            on_edge[usize::from(y)] = true;
        }
        assert!(on_edge.iter().all(|&b| b), "{name}: isolated node");
        // The skeleton follows the ink: no sample far from its stroke's edges, no edge far
        // from the samples drawn over it.
        let (gs, ge) = geometric_gaps(d, &s, &m);
        worst_sample = worst_sample.max(gs);
        worst_edge = worst_edge.max(ge);
        // The demonstration is a valid path to the goal that follows the strokes.
        let demo = CharDemo::from_strokes(&s, &m).unwrap();
        demo.validate(&s).unwrap_or_else(|e| panic!("{name}: {e}"));
        // ... and the same path in the process: a goal reached only by its last move.
        let process = CharProcess::new(s.clone());
        let path = process.demonstration(&demo).unwrap();
        assert_eq!(path.states.len(), demo.nodes.len() + 1);
        let last = path.states.len() - 1;
        assert!(
            path.states
                .iter()
                .enumerate()
                .all(|(t, x)| process.is_goal(x) == (t == last))
        );
        let steps = demo.steps(&s).unwrap();
        assert!(
            matches!(steps[0], Step::Start { to } if Some(&to) == m.strokes.iter().flatten().next())
        );
        let flat: Vec<u8> = m.strokes.iter().flatten().copied().collect();
        let mut dedup = flat.clone();
        dedup.dedup();
        assert!(
            dedup.starts_with(&demo.nodes),
            "{name}: the demo is a prefix of the strokes"
        );
        if a.character == 11 {
            k_edges.push(s.edges().len());
        }
    }
    eprintln!("largest sample-to-skeleton gap {worst_sample:.3}, edge-to-ink gap {worst_edge:.3}");
    // Measured: 0.119 and 0.100 (a stroke end snapped 0.08 across to another stroke, plus
    // contraction); the bound is the snap radius plus RDP tolerance plus slack.
    assert!(worst_sample < 0.13, "sample gap {worst_sample}");
    assert!(worst_edge < 0.13, "edge gap {worst_edge}");
    // Calibration: the thesis's 'K' has 15 edges (16 nodes).
    let mean_k = k_edges.iter().sum::<usize>() as f64 / k_edges.len() as f64;
    assert!(
        (13.5..=16.5).contains(&mean_k),
        "mean |E| of 'k' = {mean_k}"
    );
}

#[test]
fn reversed_strokes_still_give_valid_demonstrations() {
    let Some(latin) = latin() else { return };
    let params = SkeletonParams::default();
    for a in latin
        .drawings
        .iter()
        .filter(|a| a.drawing.strokes.len() >= 2)
    {
        let mut reversed = a.drawing.clone();
        reversed.strokes.reverse();
        for s in &mut reversed.strokes {
            s.reverse();
        }
        let (s, _, demo) = CharDemo::from_drawing(&reversed, &params).unwrap();
        demo.validate(&s).unwrap();
    }
}
