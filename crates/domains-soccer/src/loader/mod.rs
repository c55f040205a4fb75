//! Event loaders: StatsBomb open-data JSON ([`read_statsbomb`]), Metrica Sports CSV and JSON
//! ([`read_metrica_csv`], [`read_metrica_json`]), and folders of matches streamed one match at
//! a time ([`load_dir`]).
//!
//! Every loader produces the typed [`Match`] of [`crate::event`]: events in file order (which
//! is time order for both providers), coordinates normalised to the **acting team's** frame
//! ([`crate::pitch`]), teams indexed in order of first appearance, and a provider (StatsBomb)
//! or derived (Metrica, [`derive_possessions`]) possession number on every event. Events of a
//! type the loader does not know are counted in [`Match::skipped`] and left out; they are
//! never an error, so a newer provider release with extra event types still loads.
//!
//! Malformed input is an [`Error::Parse`] naming the file and the position (`line L column C`
//! for JSON syntax and type errors, `event K` (0-based) for a JSON event lacking a required
//! field, `line L` (1-based) for CSV); nothing here panics on any input (property-tested in
//! `tests/loaders.rs`). See [`statsbomb`] and [`metrica`] for the formats and their rules.
//!
//! # Folders
//! [`load_dir`] lists a folder once (sorted, so the order does not depend on the file
//! system) and then reads **one match per `next()`**: the stream holds only file names, so a
//! caller that drops each match before asking for the next never holds two matches' events
//! (the StatsBomb open-data repository has thousands of matches). Layouts it recognises:
//! - StatsBomb: `dir/events/*.json`, else `dir/data/events/*.json` (the open-data repository
//!   root), else `dir/*.json`; the match id is the file stem. Files are sorted by name.
//! - Metrica: `dir/Sample_Game_N/` folders (the layout of Metrica's sample-data repository),
//!   each holding a `*RawEventsData.csv` or a `*events.json` file (the CSV if both); the match
//!   id is the folder name. Games are sorted by `N` (numerically).
//!
//! A folder with at least one `Sample_Game_*` sub-folder is taken as Metrica, any other as
//! StatsBomb.

pub mod metrica;
pub mod statsbomb;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::event::Match;

pub use metrica::{derive_possessions, read_metrica_csv, read_metrica_json};
pub use statsbomb::read_statsbomb;

/// The format of one match file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Format {
    /// StatsBomb open-data event JSON.
    StatsBomb,
    /// Metrica `RawEventsData.csv` (sample games 1-2).
    MetricaCsv,
    /// Metrica `events.json` (sample game 3).
    MetricaJson,
}

/// One match file of a folder: where it is, its match id and format.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MatchFile {
    /// The event file.
    pub path: PathBuf,
    /// The match id the loader gives the match.
    pub id: String,
    /// Its format.
    pub format: Format,
}

impl MatchFile {
    /// Reads the match.
    pub fn read(&self) -> Result<Match> {
        match self.format {
            Format::StatsBomb => read_statsbomb(&self.path),
            Format::MetricaCsv => read_metrica_csv(&self.path, &self.id),
            Format::MetricaJson => read_metrica_json(&self.path, &self.id),
        }
    }
}

/// Entries of a folder (files and sub-folders), sorted by name.
fn entries(dir: &Path) -> Result<Vec<(String, PathBuf, bool)>> {
    let io = |source| Error::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let path = entry.path();
        // Follow symbolic links: a data folder is often a link to a shared copy.
        let is_dir = path.is_dir();
        out.push((
            entry.file_name().to_string_lossy().into_owned(),
            path,
            is_dir,
        ));
    }
    out.sort();
    Ok(out)
}

/// The StatsBomb event files of `dir` (`dir/events/*.json`, `dir/data/events/*.json` or
/// `dir/*.json`), sorted by file name.
pub fn statsbomb_files(dir: &Path) -> Result<Vec<MatchFile>> {
    let folder = [dir.join("events"), dir.join("data").join("events")]
        .into_iter()
        .find(|d| d.is_dir())
        .unwrap_or_else(|| dir.to_path_buf());
    let files: Vec<MatchFile> = entries(&folder)?
        .into_iter()
        // StatsBomb names its files `<match_id>.json` in lower case; other files (README,
        // `.JSON` copies) are not event files of the layout.
        .filter(|(name, _, is_dir)| {
            !is_dir && name.len() > 5 && name.as_bytes().ends_with(b".json")
        })
        .map(|(name, path, _)| MatchFile {
            id: name[..name.len() - 5].to_string(),
            path,
            format: Format::StatsBomb,
        })
        .collect();
    if files.is_empty() {
        return Err(Error::Layout {
            path: dir.to_path_buf(),
            what: "no StatsBomb event files (*.json) in it, in events/ or in data/events/".into(),
        });
    }
    Ok(files)
}

/// The number `N` of a `Sample_Game_N` folder name.
fn game_number(name: &str) -> Option<u64> {
    name.strip_prefix("Sample_Game_")?.parse().ok()
}

/// The Metrica games of `dir`: one [`MatchFile`] per `Sample_Game_N/` folder (its
/// `*RawEventsData.csv`, else its `*events.json`), sorted by `N`. A game folder without an
/// event file is an [`Error::Layout`].
pub fn metrica_games(dir: &Path) -> Result<Vec<MatchFile>> {
    let mut games: Vec<(u64, String, PathBuf)> = entries(dir)?
        .into_iter()
        .filter(|(_, _, is_dir)| *is_dir)
        .filter_map(|(name, path, _)| game_number(&name).map(|n| (n, name, path)))
        .collect();
    games.sort();
    if games.is_empty() {
        return Err(Error::Layout {
            path: dir.to_path_buf(),
            what: "no Metrica Sample_Game_N folders in it".into(),
        });
    }
    let mut out = Vec::with_capacity(games.len());
    for (_, id, folder) in games {
        let files = entries(&folder)?;
        let find = |suffix: &str| {
            files
                .iter()
                .find(|(name, _, is_dir)| !is_dir && name.ends_with(suffix))
                .map(|(_, path, _)| path.clone())
        };
        let file = if let Some(path) = find("RawEventsData.csv") {
            MatchFile {
                path,
                id,
                format: Format::MetricaCsv,
            }
        } else if let Some(path) = find("events.json") {
            MatchFile {
                path,
                id,
                format: Format::MetricaJson,
            }
        } else {
            return Err(Error::Layout {
                path: folder,
                what: "no *RawEventsData.csv or *events.json event file".into(),
            });
        };
        out.push(file);
    }
    Ok(out)
}

/// The match files of `dir`: Metrica games if it has `Sample_Game_*` sub-folders, else
/// StatsBomb event files.
pub fn match_files(dir: &Path) -> Result<Vec<MatchFile>> {
    let metrica = entries(dir)?
        .iter()
        .any(|(name, _, is_dir)| *is_dir && name.starts_with("Sample_Game_"));
    if metrica {
        metrica_games(dir)
    } else {
        statsbomb_files(dir)
    }
}

/// Streams the matches of `dir` ([`match_files`]): lists the folder now, reads one match per
/// `next()`.
pub fn load_dir(dir: &Path) -> Result<MatchStream> {
    Ok(MatchStream::new(match_files(dir)?))
}

/// A stream of matches read one per `next()` from a list of files; it holds the file list
/// only, never a match.
#[derive(Debug, Clone)]
pub struct MatchStream {
    files: std::vec::IntoIter<MatchFile>,
}

impl MatchStream {
    /// A stream over `files`, in their order.
    #[must_use]
    pub fn new(files: Vec<MatchFile>) -> Self {
        Self {
            files: files.into_iter(),
        }
    }

    /// The files not yet read.
    #[must_use]
    pub fn remaining(&self) -> &[MatchFile] {
        self.files.as_slice()
    }
}

impl Iterator for MatchStream {
    type Item = Result<Match>;

    fn next(&mut self) -> Option<Self::Item> {
        self.files.next().map(|f| f.read())
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        self.files.size_hint()
    }
}

impl ExactSizeIterator for MatchStream {}

/// Reads a whole file.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A parse error at `position`.
pub(crate) fn parse_error(
    path: &Path,
    position: impl Into<String>,
    what: impl Into<String>,
) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        position: position.into(),
        what: what.into(),
    }
}

/// A `serde_json` error as an [`Error::Parse`] at its line and column (`serde_json`'s message
/// without its own " at line L column C" suffix, which the position already says).
pub(crate) fn json_error(path: &Path, e: &serde_json::Error) -> Error {
    let mut what = e.to_string();
    if let Some(i) = what.rfind(" at line ") {
        what.truncate(i);
    }
    parse_error(
        path,
        format!("line {} column {}", e.line(), e.column()),
        what,
    )
}

/// Team names in order of first appearance; an index fits a `u8`.
#[derive(Debug, Default)]
pub(crate) struct Teams(Vec<String>);

impl Teams {
    /// The index of `name`, adding it if new; `None` past 256 teams (no real match has more
    /// than two, so that is a malformed file).
    pub(crate) fn index(&mut self, name: &str) -> Option<u8> {
        if let Some(i) = self.0.iter().position(|t| t == name) {
            return u8::try_from(i).ok();
        }
        let i = u8::try_from(self.0.len()).ok()?;
        self.0.push(name.to_string());
        Some(i)
    }

    pub(crate) fn into_names(self) -> Vec<String> {
        self.0
    }
}
