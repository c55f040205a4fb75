//! The character experiment's data: Omniglot drawings turned into skeletons, demonstrations and
//! learner examples, and the seeded train/test split.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context as _, Result, bail};
use domains_char::{CharDemo, CharProcess, Skeleton, SkeletonParams, load_alphabet};
use ioc_core::Example;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// One usable drawing: its skeleton, the drawer's stroke order on it and the learner example.
pub struct Item {
    /// `characterNN` index (1-based).
    pub character: u32,
    /// Drawer id.
    pub drawer: u32,
    pub demo: CharDemo,
    /// The demonstration on this drawing's own decision process (each drawing has its own
    /// skeleton).
    pub example: Example<CharProcess>,
}

impl Item {
    /// The drawing's decision process (the example's graph).
    pub fn process(&self) -> &CharProcess {
        self.example.graph()
    }

    /// The drawing's skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        self.process().skeleton()
    }

    /// `"character 11, drawer 3"`.
    pub fn label(&self) -> String {
        format!("character {:02}, drawer {}", self.character, self.drawer)
    }
}

/// Skeleton statistics over every usable drawing (thesis: the 'K' has 16 nodes, 15 edges).
#[derive(Debug, Clone, Serialize)]
pub struct SkeletonStats {
    pub drawings: usize,
    pub mean_nodes: f64,
    pub mean_edges: f64,
    pub max_nodes: usize,
    pub max_edges: usize,
    pub median_states: f64,
    pub max_states: f64,
}

/// The loaded alphabet: usable items and the drawings that could not be used (with why).
pub struct CharData {
    pub items: Vec<Item>,
    pub skipped: Vec<String>,
    pub stats: SkeletonStats,
}

/// Loads an Omniglot alphabet folder and builds every drawing's skeleton, demonstration and
/// example. Drawings whose skeleton or demonstration fails are listed in `skipped`; a folder
/// that is missing or unreadable is an error naming it.
pub fn load(dir: &Path) -> Result<CharData> {
    if !dir.is_dir() {
        bail!(
            "Omniglot alphabet folder {} not found: pass `--char-data DIR` or `--datasets DIR` \
             (see datasets/README.md for where to get Omniglot)",
            dir.display()
        );
    }
    let alphabet =
        load_alphabet(dir).with_context(|| format!("loading Omniglot from {}", dir.display()))?;
    let params = SkeletonParams::default();
    let mut items = Vec::new();
    let mut skipped = Vec::new();
    for d in alphabet.drawings {
        let name = format!("character{:02}/{}_{:02}", d.character, d.image, d.drawer);
        let built = CharDemo::from_drawing(&d.drawing, &params).and_then(|(skeleton, _, demo)| {
            let process = CharProcess::new(skeleton);
            let path = process.demonstration(&demo)?;
            Ok((demo, process, path))
        });
        match built {
            Ok((demo, process, path)) => match Example::new(process, path) {
                Ok(example) => items.push(Item {
                    character: d.character,
                    drawer: d.drawer,
                    demo,
                    example,
                }),
                Err(e) => skipped.push(format!("{name}: {e}")),
            },
            Err(e) => skipped.push(format!("{name}: {e}")),
        }
    }
    if items.is_empty() {
        bail!("no usable drawing in {}", dir.display());
    }
    let stats = skeleton_stats(&items);
    Ok(CharData {
        items,
        skipped,
        stats,
    })
}

#[allow(
    clippy::cast_precision_loss,
    reason = "counts of nodes and edges are tiny"
)]
fn skeleton_stats(items: &[Item]) -> SkeletonStats {
    let n = items.len() as f64;
    let nodes: Vec<usize> = items.iter().map(|i| i.skeleton().nodes().len()).collect();
    let edges: Vec<usize> = items.iter().map(|i| i.skeleton().edges().len()).collect();
    let mut states: Vec<f64> = items
        .iter()
        .map(|i| i.skeleton().state_space_size())
        .collect();
    states.sort_by(f64::total_cmp);
    SkeletonStats {
        drawings: items.len(),
        mean_nodes: nodes.iter().sum::<usize>() as f64 / n,
        mean_edges: edges.iter().sum::<usize>() as f64 / n,
        max_nodes: nodes.iter().copied().max().unwrap_or(0),
        max_edges: edges.iter().copied().max().unwrap_or(0),
        median_states: states[states.len() / 2],
        max_states: states.last().copied().unwrap_or(0.0),
    }
}

/// A seeded split of drawings (given by their character ids, in item order) into test and
/// training indices: `test_per_character` drawings of every character go to test, then
/// `train` of the rest (all of them if fewer) to training. Both lists are in a seeded random
/// order (so a prefix is itself a random subset: `--quick` takes prefixes).
pub fn split(
    characters: &[u32],
    test_per_character: usize,
    train: usize,
    seed: u64,
) -> (Vec<usize>, Vec<usize>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut by_char: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for (i, &c) in characters.iter().enumerate() {
        by_char.entry(c).or_default().push(i);
    }
    let mut test = Vec::new();
    let mut pool = Vec::new();
    for group in by_char.values_mut() {
        group.shuffle(&mut rng);
        let k = test_per_character.min(group.len());
        test.extend_from_slice(&group[..k]);
        pool.extend_from_slice(&group[k..]);
    }
    pool.shuffle(&mut rng);
    pool.truncate(train);
    test.shuffle(&mut rng);
    (pool, test)
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;

    #[test]
    fn split_is_seeded_disjoint_and_stratified() {
        // 26 characters x 20 drawings, as the Latin alphabet.
        let chars: Vec<u32> = (1..=26).flat_map(|c| std::iter::repeat_n(c, 20)).collect();
        let (train, test) = split(&chars, 2, 400, 7);
        assert_eq!((train.len(), test.len()), (400, 52));
        let a: HashSet<usize> = train.iter().copied().collect();
        let b: HashSet<usize> = test.iter().copied().collect();
        assert!(a.is_disjoint(&b));
        assert_eq!(a.len(), 400);
        for c in 1..=26 {
            assert_eq!(test.iter().filter(|&&i| chars[i] == c).count(), 2, "{c}");
        }
        assert_eq!(split(&chars, 2, 400, 7), (train.clone(), test.clone()));
        assert_ne!(split(&chars, 2, 400, 8).0, train);
        // Fewer drawings than asked for: all of the rest.
        let (train, test) = split(&chars[..30], 2, 400, 7);
        assert_eq!((train.len(), test.len()), (26, 4));
    }
}
