//! The soccer experiment's data: every match of the StatsBomb and Metrica folders streamed one
//! at a time, its open-play possessions extracted and turned into demonstrations on one shared
//! pitch model, and the held-out test game.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use domains_soccer::{
    ExtractParams, ExtractStats, Grid, Possession, SoccerProcess, load_dir, possessions,
};
use ioc_core::Example;
use serde::Serialize;

use crate::experiments::comparison::TestCase;

/// One possession as a learner example.
pub struct Item {
    pub possession: Possession,
    pub example: Example<SoccerProcess>,
}

impl TestCase for Item {
    type Graph = SoccerProcess;

    fn example(&self) -> &Example<SoccerProcess> {
        &self.example
    }

    fn label(&self) -> String {
        format!(
            "{} possession {} ({}, {} actions)",
            self.possession.match_id,
            self.possession.index,
            self.possession.team,
            self.possession.actions.len()
        )
    }
}

/// One match's possessions.
pub struct Game {
    pub id: String,
    pub source: &'static str,
    pub items: Vec<Item>,
}

/// Per-source extraction counts.
#[derive(Debug, Clone, Serialize)]
pub struct SourceStats {
    pub folder: String,
    pub matches: usize,
    pub stats: ExtractStats,
}

/// Everything loaded.
pub struct SoccerData {
    pub games: Vec<Game>,
    pub sources: BTreeMap<&'static str, SourceStats>,
    /// Seconds to load and extract all matches.
    pub load_seconds: f64,
    /// Possessions that the decision process could not take, with the reason.
    pub rejected: Vec<String>,
}

/// Loads every match of the given folders (streamed, one match in memory at a time) into one
/// pitch model. A folder that does not exist is an error naming it.
pub fn load(folders: &[(&'static str, PathBuf)], model: &SoccerProcess) -> Result<SoccerData> {
    let started = std::time::Instant::now();
    let params = ExtractParams::default();
    let mut games = Vec::new();
    let mut sources = BTreeMap::new();
    let mut rejected = Vec::new();
    for (source, dir) in folders {
        if !dir.is_dir() {
            bail!("{source} data folder {} does not exist", dir.display());
        }
        let mut total = ExtractStats::default();
        let mut matches = 0;
        for m in load_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
            let m = m?;
            let (poss, stats) = possessions(&m, &params);
            total.merge(&stats);
            matches += 1;
            let mut items = Vec::with_capacity(poss.len());
            for p in poss {
                match model
                    .for_possession(&p)
                    .map_err(anyhow::Error::from)
                    .and_then(|(process, demo)| Ok(Example::new(process, demo)?))
                {
                    Ok(example) => items.push(Item {
                        possession: p,
                        example,
                    }),
                    Err(e) => {
                        rejected.push(format!("{} possession {}: {e:#}", p.match_id, p.index));
                    }
                }
            }
            games.push(Game {
                id: m.id.clone(),
                source,
                items,
            });
        }
        sources.insert(
            *source,
            SourceStats {
                folder: dir.display().to_string(),
                matches,
                stats: total,
            },
        );
    }
    if games.is_empty() {
        bail!("no matches found in {folders:?}");
    }
    Ok(SoccerData {
        games,
        sources,
        load_seconds: started.elapsed().as_secs_f64(),
        rejected,
    })
}

/// The shared pitch model.
pub fn model() -> Result<SoccerProcess> {
    Ok(SoccerProcess::new(Grid::THESIS, 0)?)
}

/// The folders to read: the flags if given (only those), else both defaults under `datasets`.
pub fn folders(
    statsbomb: Option<&Path>,
    metrica: Option<&Path>,
    datasets: &Path,
) -> Vec<(&'static str, PathBuf)> {
    match (statsbomb, metrica) {
        (None, None) => vec![
            ("statsbomb", datasets.join("statsbomb")),
            ("metrica", datasets.join("metrica")),
        ],
        (s, m) => s
            .map(|d| ("statsbomb", d.to_path_buf()))
            .into_iter()
            .chain(m.map(|d| ("metrica", d.to_path_buf())))
            .collect(),
    }
}
