//! Metrica Sports sample event data: `Sample_Game_N_RawEventsData.csv` (games 1-2) and
//! `Sample_Game_N_events.json` (game 3).
//!
//! # Formats
//! **CSV**: a header line `Team,Type,Subtype,Period,Start Frame,Start Time [s],End Frame,End
//! Time [s],From,To,Start X,Start Y,End X,End Y` (checked, case-insensitively), then one event
//! per line with exactly 14 comma-separated fields (no quoting: Metrica's files have none).
//! `Subtype` joins several subtypes with `-` (`HEAD-INTERCEPTION`). Numbers are decimal;
//! `NaN` or an empty field is a missing value; `Period` is an integer `1..=255`; `Start Time`
//! must be finite. Blank lines are ignored, a trailing `\r` and a UTF-8 byte-order mark too.
//!
//! **JSON**: `{"data": [...], "metadata": ...}` (`metadata` ignored); each event has
//! `team.name`, `type.name`, `subtypes` (`null`, one `{"name": ...}` object or a list of
//! them), `period`, `start` and `end` `{frame, time, x, y}` (`x`/`y` `null` when missing).
//! Required: `team.name`, `type.name`, `period` and a finite `start.time`.
//!
//! Coordinates are in `[0, 1]` (slightly outside when the ball leaves the pitch), `(0, 0)` the
//! top-left corner, on a **fixed** pitch: a team attacks one way in a period and the other way
//! after half time. [`Event::time`] is measured from the first event of its period (Metrica's
//! clock runs from the kick-off of the match).
//!
//! Errors: a wrong column count, a non-numeric number, a bad period, an empty team or type, a
//! bad header or an empty file is an [`Error::Parse`](crate::Error::Parse) at the 1-based
//! `line L` (non-UTF-8 bytes on their line); JSON syntax and type errors at `serde_json`'s
//! `line L column C`, a missing required field at `event K` (0-based index in `data`), no
//! `data` array at `top level`.
//!
//! # Event types
//!
//! | `Type` | subtypes | [`EventKind`] |
//! |---|---|---|
//! | PASS | with CLEARANCE | `Clearance` (it reached a team-mate) |
//! | PASS | otherwise (HEAD, GOAL KICK, CROSS, ...) | `Pass { cross: CROSS present, complete: OFFSIDE absent }` |
//! | SHOT | any | `Shot` |
//! | CARRY | any | `Carry` (game 3 only) |
//! | BALL LOST | with CLEARANCE | `Clearance` with its end point |
//! | BALL LOST | with THEFT, FORCED, OFFSIDE, HAND BALL, REFEREE HIT or WOODWORK | `BallLost` |
//! | BALL LOST | with END HALF | `Other` (the period ended) |
//! | BALL LOST | otherwise (none, INTERCEPTION, HEAD, CROSS, GOAL KICK, DEEP BALL, ...) | `Pass { cross: CROSS present, complete: false }` |
//! | RECOVERY | any | `Recovery` |
//! | BALL OUT | with CLEARANCE | `Clearance` |
//! | BALL OUT | otherwise | `BallOut` |
//! | SET PIECE | any | `SetPiece` |
//! | FAULT RECEIVED | any | `Foul` |
//! | CHALLENGE | with FAULT, without ADVANTAGE | `Foul` |
//! | CHALLENGE | otherwise | `Other` |
//! | CARD | any | `Other` |
//! | anything else | | counted in [`Match::skipped`], left out |
//!
//! A `BALL LOST` row that is not a theft, a forced loss or a clearance is Metrica's record of
//! a pass that did not reach a team-mate (in games 1-2 its start and end points lie a median
//! 16-23 m apart), so it becomes an incomplete pass like StatsBomb's, and the possession's
//! last decision is kept. The kind depends on the subtypes only, never on whether the
//! coordinates are present.
//!
//! # Attacking direction
//! For each period the loader decides which way each team attacks from the evidence below,
//! taken in order; the first tier that separates the two teams decides, and the two teams
//! always attack opposite ways:
//! 1. shots: the mean of `Start X - 0.5` over the team's shots (shots are taken in the
//!    opponent's half);
//! 2. goal kicks (a PASS or BALL LOST with subtype GOAL KICK): the mean of `0.5 - Start X`
//!    (taken at the team's own goal);
//! 3. the mean forward progress `End X - Start X` of the team's passes.
//!
//! For a period with teams `A` (the lower index) and `B`, tier `k` gives the score
//! `s = e_k(A) - e_k(B)` (a team without such events contributes 0): `A` attacks towards
//! `x = 1` iff `s > 0`, towards `x = 0` iff `s < 0`, and `s = 0` passes to the next tier. A
//! period that no tier decides takes, per team, the direction of the nearest decided period
//! flipped once per period in between (teams change ends every period), and a match without
//! any evidence lets `A` attack towards `x = 1`. Every event is then normalised with
//! [`RawPitch::METRICA`]`.normalise(x, y, attacks_positive_x)` for its acting team. The rule is
//! symmetric: rotating every coordinate by 180 degrees flips every score and gives the same
//! normalised events (tested). On the real games the shot tier decides every period and the
//! other two tiers agree with it (the unit test below checks this on the real files).
//!
//! # Possessions and open play ([`derive_possessions`])
//! Metrica numbers no possessions, so the loader derives them from the event sequence and
//! stores them in [`Event::possession`] / [`Event::possession_team`], so that the extraction
//! treats both sources alike. A possession **opens** at a `SetPiece` (for its team), or at a
//! `Recovery` or a ball action (pass, carry, shot, clearance) of a team when no possession is
//! open or the open one is the other team's. It **closes** after its team's shot, incomplete
//! pass or `BallLost`, and after any `BallOut` or `Foul`; the next opening event starts a new
//! possession (of either team). A new period closes it too. [`Event::open_play`] is `false`
//! for every event of a possession that opened with a `SetPiece` (the restart and everything
//! after it until the ball changes hands or play stops) and `true` otherwise, which matches
//! StatsBomb's per-possession `play_pattern`. Events before the first opening have no
//! possession. The real games (1745, 1935 and 3620 events, every type known) give 374, 340
//! and 561 possessions, 77, 80 and 90 of them opened by a set piece.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde::Deserialize;

use crate::error::Result;
use crate::event::{Event, EventKind, Match, Source};
use crate::loader::{Teams, json_error, parse_error, read_bytes};
use crate::pitch::RawPitch;

/// The CSV header.
const HEADER: [&str; 14] = [
    "Team",
    "Type",
    "Subtype",
    "Period",
    "Start Frame",
    "Start Time [s]",
    "End Frame",
    "End Time [s]",
    "From",
    "To",
    "Start X",
    "Start Y",
    "End X",
    "End Y",
];

/// One event as read, before normalisation; missing coordinates are `NaN`.
#[derive(Debug, Clone)]
struct Row {
    team: u8,
    kind: String,
    subtypes: Vec<String>,
    period: u8,
    time: f64,
    start: [f64; 2],
    end: [f64; 2],
}

impl Row {
    fn has(&self, subtype: &str) -> bool {
        self.subtypes.iter().any(|s| s == subtype)
    }
}

/// The kind of a row, `None` for an unknown type (table in the module docs).
fn kind_of(row: &Row) -> Option<EventKind> {
    let has = |s: &str| row.has(s);
    // A clearance is a clearance whether it found a team-mate (PASS), the other team
    // (BALL LOST) or the touchline (BALL OUT).
    if has("CLEARANCE") && matches!(row.kind.as_str(), "PASS" | "BALL LOST" | "BALL OUT") {
        return Some(EventKind::Clearance);
    }
    Some(match row.kind.as_str() {
        "PASS" => EventKind::Pass {
            cross: has("CROSS"),
            complete: !has("OFFSIDE"),
        },
        "SHOT" => EventKind::Shot,
        "CARRY" => EventKind::Carry,
        "BALL LOST" if has("END HALF") => EventKind::Other,
        "BALL LOST"
            if [
                "THEFT",
                "FORCED",
                "OFFSIDE",
                "HAND BALL",
                "REFEREE HIT",
                "WOODWORK",
            ]
            .iter()
            .any(|s| has(s)) =>
        {
            EventKind::BallLost
        }
        "BALL LOST" => EventKind::Pass {
            cross: has("CROSS"),
            complete: false,
        },
        "RECOVERY" => EventKind::Recovery,
        "BALL OUT" => EventKind::BallOut,
        "SET PIECE" => EventKind::SetPiece,
        "FAULT RECEIVED" => EventKind::Foul,
        "CHALLENGE" if has("FAULT") && !has("ADVANTAGE") => EventKind::Foul,
        "CHALLENGE" | "CARD" => EventKind::Other,
        _ => return None,
    })
}

/// Parses a numeric CSV field: `NaN` or empty is missing (`NaN`).
fn number(path: &Path, line: usize, column: &str, s: &str) -> Result<f64> {
    let s = s.trim();
    if s.is_empty() {
        return Ok(f64::NAN);
    }
    s.parse::<f64>().map_err(|_| {
        parse_error(
            path,
            format!("line {line}"),
            format!("non-numeric {column} {s:?}"),
        )
    })
}

/// Reads a Metrica `RawEventsData.csv` file as match `match_id`.
pub fn read_metrica_csv(path: &Path, match_id: &str) -> Result<Match> {
    let (teams, rows) = csv_rows(path)?;
    Ok(build_match(match_id, teams, &rows))
}

/// The rows of a CSV file.
fn csv_rows(path: &Path) -> Result<(Teams, Vec<Row>)> {
    let bytes = read_bytes(path)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = bytecount_lines(&bytes[..e.valid_up_to()]);
        parse_error(path, format!("line {line}"), "not UTF-8")
    })?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .split('\n')
        .map(|l| l.strip_suffix('\r').unwrap_or(l))
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((header_line, header)) = lines.next() else {
        return Err(parse_error(path, "line 1", "empty file (no header line)"));
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    if columns.len() != HEADER.len()
        || columns
            .iter()
            .zip(HEADER)
            .any(|(c, h)| !c.eq_ignore_ascii_case(h))
    {
        return Err(parse_error(
            path,
            format!("line {header_line}"),
            format!(
                "unexpected header {header:?}, expected {:?}",
                HEADER.join(",")
            ),
        ));
    }
    let mut teams = Teams::default();
    let mut rows = Vec::new();
    for (n, line) in lines {
        let f: Vec<&str> = line.split(',').collect();
        let at = || format!("line {n}");
        if f.len() != HEADER.len() {
            return Err(parse_error(
                path,
                at(),
                format!("expected {} columns, found {}", HEADER.len(), f.len()),
            ));
        }
        let team = f[0].trim();
        let kind = f[1].trim().to_ascii_uppercase();
        if team.is_empty() || kind.is_empty() {
            return Err(parse_error(path, at(), "empty Team or Type"));
        }
        let period = f[3]
            .trim()
            .parse::<u8>()
            .ok()
            .filter(|&p| p >= 1)
            .ok_or_else(|| parse_error(path, at(), format!("bad period {:?}", f[3].trim())))?;
        let mut num = [0.0; 14];
        for c in [4, 5, 6, 7, 10, 11, 12, 13] {
            num[c] = number(path, n, HEADER[c], f[c])?;
        }
        if !num[5].is_finite() {
            return Err(parse_error(
                path,
                at(),
                "Start Time [s] must be a finite number",
            ));
        }
        let team = teams
            .index(team)
            .ok_or_else(|| parse_error(path, at(), "more than 256 teams"))?;
        rows.push(Row {
            team,
            kind,
            subtypes: f[2]
                .split('-')
                .map(|s| s.trim().to_ascii_uppercase())
                .filter(|s| !s.is_empty())
                .collect(),
            period,
            time: num[5],
            start: [num[10], num[11]],
            end: [num[12], num[13]],
        });
    }
    Ok((teams, rows))
}

/// The 1-based line of the byte after `prefix`.
fn bytecount_lines(prefix: &[u8]) -> usize {
    // A file that is not UTF-8 is rare, and this runs once for it.
    #[allow(clippy::naive_bytecount)]
    let newlines = prefix.iter().filter(|&&b| b == b'\n').count();
    newlines + 1
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct Named {
    name: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Subtypes {
    One(Named),
    Many(Vec<Named>),
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct RawPoint {
    time: Option<f64>,
    x: Option<f64>,
    y: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct RawEvent {
    team: Option<Named>,
    #[serde(rename = "type")]
    kind: Option<Named>,
    subtypes: Option<Subtypes>,
    period: Option<u8>,
    start: Option<RawPoint>,
    end: Option<RawPoint>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct RawFile {
    data: Option<Vec<RawEvent>>,
}

/// Reads a Metrica `events.json` file as match `match_id`.
pub fn read_metrica_json(path: &Path, match_id: &str) -> Result<Match> {
    let (teams, rows) = json_rows(path)?;
    Ok(build_match(match_id, teams, &rows))
}

/// The rows of a JSON file.
fn json_rows(path: &Path) -> Result<(Teams, Vec<Row>)> {
    let bytes = read_bytes(path)?;
    let file: RawFile = serde_json::from_slice(&bytes).map_err(|e| json_error(path, &e))?;
    drop(bytes);
    let data = file
        .data
        .ok_or_else(|| parse_error(path, "top level", "no \"data\" array"))?;
    let mut teams = Teams::default();
    let mut rows = Vec::with_capacity(data.len());
    for (k, e) in data.iter().enumerate() {
        let at = || format!("event {k}");
        let missing = |field: &str| parse_error(path, at(), format!("missing {field}"));
        let team = e
            .team
            .as_ref()
            .and_then(|t| t.name.as_deref())
            .ok_or_else(|| missing("team.name"))?;
        let kind = e
            .kind
            .as_ref()
            .and_then(|t| t.name.as_deref())
            .ok_or_else(|| missing("type.name"))?;
        let period = e.period.ok_or_else(|| missing("period"))?;
        if period == 0 {
            return Err(parse_error(path, at(), "period 0"));
        }
        let time = e
            .start
            .as_ref()
            .and_then(|s| s.time)
            .filter(|t| t.is_finite())
            .ok_or_else(|| missing("start.time"))?;
        let point = |p: Option<&RawPoint>| {
            let (x, y) = p.map_or((None, None), |p| (p.x, p.y));
            [x.unwrap_or(f64::NAN), y.unwrap_or(f64::NAN)]
        };
        let subtypes = match &e.subtypes {
            None => Vec::new(),
            Some(Subtypes::One(n)) => n.name.iter().cloned().collect(),
            Some(Subtypes::Many(list)) => list.iter().filter_map(|n| n.name.clone()).collect(),
        };
        rows.push(Row {
            team: teams
                .index(team)
                .ok_or_else(|| parse_error(path, at(), "more than 256 teams"))?,
            kind: kind.trim().to_ascii_uppercase(),
            subtypes: subtypes
                .into_iter()
                .map(|s| s.trim().to_ascii_uppercase())
                .collect(),
            period,
            time,
            start: point(e.start.as_ref()),
            end: point(e.end.as_ref()),
        });
    }
    Ok((teams, rows))
}

/// Which tier of the direction rule decided a period (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Evidence {
    Shots,
    GoalKicks,
    PassProgress,
    NearestPeriod,
    Default,
}

/// The mean of `f(row)` over the rows of `team` in `period` that `select` picks and where
/// `f` is finite; `None` if there are none.
fn mean_of(
    rows: &[Row],
    period: u8,
    team: u8,
    select: impl Fn(&Row) -> bool,
    f: impl Fn(&Row) -> f64,
) -> Option<f64> {
    let (sum, n) = rows
        .iter()
        .filter(|r| r.period == period && r.team == team && select(r))
        .map(&f)
        .filter(|v| v.is_finite())
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// The three evidence tiers of `team` in `period`.
fn tiers(rows: &[Row], period: u8, team: u8) -> [Option<f64>; 3] {
    [
        mean_of(
            rows,
            period,
            team,
            |r| r.kind == "SHOT",
            |r| r.start[0] - 0.5,
        ),
        mean_of(
            rows,
            period,
            team,
            |r| (r.kind == "PASS" || r.kind == "BALL LOST") && r.has("GOAL KICK"),
            |r| 0.5 - r.start[0],
        ),
        mean_of(
            rows,
            period,
            team,
            |r| r.kind == "PASS",
            |r| r.end[0] - r.start[0],
        ),
    ]
}

/// Per `(period, team)`: whether the team attacks towards raw `x = 1`, and the tier that
/// decided the period.
fn directions(rows: &[Row]) -> BTreeMap<(u8, u8), (bool, Evidence)> {
    let mut teams_of: BTreeMap<u8, BTreeSet<u8>> = BTreeMap::new();
    for r in rows {
        teams_of.entry(r.period).or_default().insert(r.team);
    }
    let mut out = BTreeMap::new();
    let mut undecided = Vec::new();
    for (&period, teams) in &teams_of {
        let mut it = teams.iter().copied();
        let Some(a) = it.next() else { continue };
        let others: Vec<u8> = it.collect();
        let ev_a = tiers(rows, period, a);
        let ev_o: Vec<[Option<f64>; 3]> = others.iter().map(|&t| tiers(rows, period, t)).collect();
        let mut decided = None;
        for (k, by) in [Evidence::Shots, Evidence::GoalKicks, Evidence::PassProgress]
            .into_iter()
            .enumerate()
        {
            let other = if ev_o.is_empty() {
                0.0
            } else {
                ev_o.iter().map(|e| e[k].unwrap_or(0.0)).sum::<f64>() / ev_o.len() as f64
            };
            let score = ev_a[k].unwrap_or(0.0) - other;
            if score > 0.0 {
                decided = Some((true, by));
            } else if score < 0.0 {
                decided = Some((false, by));
            }
            if decided.is_some() {
                break;
            }
        }
        if let Some((dir, by)) = decided {
            out.insert((period, a), (dir, by));
            for &t in &others {
                out.insert((period, t), (!dir, by));
            }
        } else {
            undecided.push((period, a, others));
        }
    }
    let decided: Vec<((u8, u8), bool)> = out.iter().map(|(&k, &(d, _))| (k, d)).collect();
    for (period, a, others) in undecided {
        // The nearest decided period of team `a`, the earlier one on a tie; teams change
        // ends every period.
        let nearest = decided
            .iter()
            .filter(|((_, t), _)| *t == a)
            .min_by_key(|((p, _), _)| (p.abs_diff(period), *p))
            .map(|&((p, _), d)| d ^ (p.abs_diff(period) % 2 == 1));
        let (dir, by) = nearest.map_or((true, Evidence::Default), |d| (d, Evidence::NearestPeriod));
        out.insert((period, a), (dir, by));
        for t in others {
            out.insert((period, t), (!dir, by));
        }
    }
    out
}

/// Normalises the rows, maps their kinds and derives possessions.
fn build_match(match_id: &str, teams: Teams, rows: &[Row]) -> Match {
    let dirs = directions(rows);
    let mut period_start: BTreeMap<u8, f64> = BTreeMap::new();
    for r in rows {
        let t = period_start.entry(r.period).or_insert(r.time);
        *t = t.min(r.time);
    }
    let mut skipped = BTreeMap::new();
    let mut events = Vec::with_capacity(rows.len());
    for r in rows {
        let Some(kind) = kind_of(r) else {
            *skipped.entry(r.kind.clone()).or_insert(0) += 1;
            continue;
        };
        // Every (period, team) of a row has a direction (`directions` covers all of them).
        let attacks_positive_x = dirs.get(&(r.period, r.team)).is_none_or(|d| d.0);
        let norm = |p: [f64; 2]| RawPitch::METRICA.normalise(p[0], p[1], attacks_positive_x);
        events.push(Event {
            period: r.period,
            time: r.time - period_start.get(&r.period).copied().unwrap_or(0.0),
            team: r.team,
            kind,
            start: norm(r.start),
            end: norm(r.end),
            possession: None,
            possession_team: None,
            open_play: false,
        });
    }
    derive_possessions(&mut events);
    Match {
        id: match_id.to_string(),
        source: Source::Metrica,
        teams: teams.into_names(),
        events,
        skipped,
    }
}

/// Fills [`Event::possession`], [`Event::possession_team`] and [`Event::open_play`] from the
/// event sequence, for a source without possession numbers (rules in the module docs).
/// Possessions are numbered from 1 in event order.
pub fn derive_possessions(events: &mut [Event]) {
    let mut number = 0u32;
    // (number, team, opened with a set piece)
    let mut current: Option<(u32, u8, bool)> = None;
    let mut closed = true;
    let mut period = None;
    for e in events.iter_mut() {
        if period != Some(e.period) {
            period = Some(e.period);
            current = None;
            closed = true;
        }
        let opens = match e.kind {
            EventKind::SetPiece => true,
            EventKind::Recovery
            | EventKind::Pass { .. }
            | EventKind::Carry
            | EventKind::Shot
            | EventKind::Clearance => closed || current.is_none_or(|(_, t, _)| t != e.team),
            _ => false,
        };
        if opens {
            number = number.saturating_add(1);
            current = Some((number, e.team, e.kind == EventKind::SetPiece));
            closed = false;
        }
        (e.possession, e.possession_team, e.open_play) = match current {
            Some((n, t, set_piece)) => (Some(n), Some(t), !set_piece),
            None => (None, None, false),
        };
        let own = current.is_some_and(|(_, t, _)| t == e.team);
        match e.kind {
            EventKind::Shot
            | EventKind::Pass {
                complete: false, ..
            }
            | EventKind::BallLost
                if own =>
            {
                closed = true;
            }
            EventKind::BallOut | EventKind::Foul => closed = true,
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn datasets() -> Option<std::path::PathBuf> {
        let root = std::env::var_os("IOC_DATASETS").map_or_else(
            || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
            std::path::PathBuf::from,
        );
        let dir = root.join("metrica");
        dir.is_dir().then_some(dir)
    }

    fn read_rows(game: &crate::loader::MatchFile) -> Vec<Row> {
        match game.format {
            crate::loader::Format::MetricaCsv => csv_rows(&game.path).unwrap().1,
            _ => json_rows(&game.path).unwrap().1,
        }
    }

    /// On the real games, shots decide every period and the goal-kick and pass-progress tiers
    /// agree with them for both teams.
    #[test]
    fn real_games_directions_agree_across_tiers() {
        let Some(dir) = datasets() else {
            eprintln!("SKIPPED: no metrica data set (set IOC_DATASETS)");
            return;
        };
        for game in crate::loader::metrica_games(&dir).unwrap() {
            let rows = read_rows(&game);
            let dirs = directions(&rows);
            assert!(!dirs.is_empty());
            for (&(period, team), &(attacks_pos, by)) in &dirs {
                assert_eq!(by, Evidence::Shots, "{} period {period}", game.id);
                let t = tiers(&rows, period, team);
                let sign = if attacks_pos { 1.0 } else { -1.0 };
                for (k, e) in t.iter().enumerate() {
                    if let Some(e) = e {
                        assert!(
                            e * sign > 0.0,
                            "{} period {period} team {team} tier {k}: {e}",
                            game.id
                        );
                    }
                }
                println!(
                    "{} period {period} team {team}: attacks {} (tiers {t:?})",
                    game.id,
                    if attacks_pos { "+x" } else { "-x" }
                );
            }
        }
    }

    #[test]
    fn undecided_periods_follow_the_nearest_decided_one() {
        let row = |team, kind: &str, period, sx, ex| Row {
            team,
            kind: kind.into(),
            subtypes: vec![],
            period,
            time: 0.0,
            start: [sx, 0.5],
            end: [ex, 0.5],
        };
        // Period 1: team 0 shoots at x = 0.9; period 2: no evidence (a recovery only);
        // period 3: no evidence either.
        let rows = vec![
            row(0, "SHOT", 1, 0.9, 1.0),
            row(1, "RECOVERY", 1, 0.5, f64::NAN),
            row(0, "RECOVERY", 2, 0.5, f64::NAN),
            row(1, "RECOVERY", 2, 0.5, f64::NAN),
            row(0, "RECOVERY", 3, 0.5, f64::NAN),
        ];
        let d = directions(&rows);
        assert_eq!(d[&(1, 0)], (true, Evidence::Shots));
        assert_eq!(d[&(1, 1)], (false, Evidence::Shots));
        assert_eq!(d[&(2, 0)], (false, Evidence::NearestPeriod));
        assert_eq!(d[&(2, 1)], (true, Evidence::NearestPeriod));
        assert_eq!(d[&(3, 0)], (true, Evidence::NearestPeriod));
        // No evidence at all: the first team attacks +x.
        let d = directions(&rows[1..2]);
        assert_eq!(d[&(1, 1)], (true, Evidence::Default));
    }
}
