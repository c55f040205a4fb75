//! StatsBomb open-data event files (`data/events/<match_id>.json`).
//!
//! # Format
//! A JSON array of events in time order. The fields read (all others are ignored):
//!
//! | field | use | required |
//! |---|---|---|
//! | `type.name` | the [`EventKind`] (table below) | yes |
//! | `period` | 1, 2 (3, 4 extra time, 5 penalties) | yes |
//! | `timestamp` | `"HH:MM:SS.mmm"` since the start of the period: [`Event::time`] | yes |
//! | `team.name` | the acting team | yes |
//! | `possession`, `possession_team.name` | the provider's possession | no |
//! | `play_pattern.name` | open play iff `"Regular Play"` or `"From Counter"` | no (absent: not open play) |
//! | `location` `[x, y]` | [`Event::start`] | no |
//! | `pass.end_location`, `carry.end_location`, `shot.end_location` `[x, y(, z)]` | [`Event::end`] | no |
//! | `pass.cross`, `pass.outcome` | cross; complete iff no outcome | no |
//! | `foul_committed.advantage` | a foul with advantage played is not a stoppage | no |
//!
//! Coordinates are on StatsBomb's 120 x 80 grid and given for the **acting** team attacking
//! towards `x = 120` (`y = 0` on its left touchline), so every point is normalised with
//! [`RawPitch::STATSBOMB`]`.normalise(x, y, true)`; a `z` (shot height) is ignored.
//! `play_pattern` describes the whole possession (how it began), so [`Event::open_play`] is
//! the same for all events of a possession: in the two real matches every set-piece pass
//! (throw-in, free kick, corner, goal kick, kick-off) is the first ball action of a possession
//! whose pattern names that set piece.
//!
//! | `type.name` | [`EventKind`] |
//! |---|---|
//! | Pass | `Pass { cross, complete }` |
//! | Carry | `Carry` |
//! | Shot | `Shot` |
//! | Clearance | `Clearance` (no end location in the data) |
//! | Dispossessed, Miscontrol | `BallLost` |
//! | Ball Recovery, Interception | `Recovery` |
//! | Foul Committed | `Foul` (`Other` if `advantage` was played: play went on) |
//! | Ball Receipt\*, Pressure, Duel, Block, Dribble, Dribbled Past, Goal Keeper, Foul Won, Shield, 50/50, Error, Offside, Own Goal For/Against, Half Start/End, Starting XI, Substitution, Tactical Shift, Bad Behaviour, Injury Stoppage, Player On/Off, Referee Ball-Drop, Camera On/off | `Other` |
//! | anything else | counted in [`Match::skipped`], left out |
//!
//! On the two real files (4027 and 4009 events) every type is known; they hold 198 and 144
//! possessions, 110 and 91 of them open play.
//!
//! # Errors
//! A JSON syntax error or a field of the wrong type (e.g. a string `period`) is an
//! [`Error::Parse`](crate::Error::Parse) at `serde_json`'s `line L column C`; an event without a required field, a
//! malformed timestamp, a period 0 or a location with fewer than two numbers is an
//! [`Error::Parse`](crate::Error::Parse) at `event K` (0-based index in the array).

use std::path::Path;

use serde::Deserialize;

use crate::error::Result;
use crate::event::{Event, EventKind, Match, Source};
use crate::loader::{Teams, json_error, parse_error, read_bytes};
use crate::pitch::{PitchPoint, RawPitch};

/// `{"name": ...}` objects (type, team, play pattern, outcome).
#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct Named {
    name: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct RawPass {
    end_location: Option<Vec<f64>>,
    cross: Option<bool>,
    outcome: Option<Named>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct RawEnd {
    end_location: Option<Vec<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct RawFoul {
    advantage: Option<bool>,
}

/// One event as stored; every field is optional here so that a missing required field is
/// reported as `event K` rather than as serde's position of the closing brace.
#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct RawEvent {
    #[serde(rename = "type")]
    kind: Option<Named>,
    period: Option<u8>,
    timestamp: Option<String>,
    team: Option<Named>,
    possession: Option<u32>,
    possession_team: Option<Named>,
    play_pattern: Option<Named>,
    location: Option<Vec<f64>>,
    pass: Option<RawPass>,
    carry: Option<RawEnd>,
    shot: Option<RawEnd>,
    foul_committed: Option<RawFoul>,
}

/// The kind of a known event type, `None` for an unknown one.
fn kind_of(e: &RawEvent, name: &str) -> Option<EventKind> {
    Some(match name {
        "Pass" => {
            let pass = e.pass.as_ref();
            EventKind::Pass {
                cross: pass.and_then(|p| p.cross).unwrap_or(false),
                // StatsBomb records an outcome only for passes that did not reach a
                // team-mate (Incomplete, Out, Pass Offside, Unknown, Injury Clearance).
                complete: pass.is_none_or(|p| p.outcome.is_none()),
            }
        }
        "Carry" => EventKind::Carry,
        "Shot" => EventKind::Shot,
        "Clearance" => EventKind::Clearance,
        "Dispossessed" | "Miscontrol" => EventKind::BallLost,
        "Ball Recovery" | "Interception" => EventKind::Recovery,
        "Foul Committed" => {
            if e.foul_committed.as_ref().and_then(|f| f.advantage) == Some(true) {
                EventKind::Other
            } else {
                EventKind::Foul
            }
        }
        "Ball Receipt*" | "Pressure" | "Duel" | "Block" | "Dribble" | "Dribbled Past"
        | "Goal Keeper" | "Foul Won" | "Shield" | "50/50" | "Error" | "Offside"
        | "Own Goal For" | "Own Goal Against" | "Half Start" | "Half End" | "Starting XI"
        | "Substitution" | "Tactical Shift" | "Bad Behaviour" | "Injury Stoppage" | "Player On"
        | "Player Off" | "Referee Ball-Drop" | "Camera On" | "Camera off" | "Camera Off" => {
            EventKind::Other
        }
        _ => return None,
    })
}

/// Seconds of `"HH:MM:SS.mmm"` (`HH` and `MM` integers, `SS.mmm` a decimal).
pub(crate) fn parse_timestamp(s: &str) -> Option<f64> {
    let mut parts = s.trim().split(':');
    let (h, m, sec) = (parts.next()?, parts.next()?, parts.next()?);
    if parts.next().is_some() {
        return None;
    }
    let h: u32 = h.parse().ok()?;
    let m: u32 = m.parse().ok()?;
    let sec: f64 = sec.parse().ok()?;
    if m >= 60 || !(0.0..60.0).contains(&sec) {
        return None;
    }
    Some(f64::from(h) * 3600.0 + f64::from(m) * 60.0 + sec)
}

/// Reads one StatsBomb event file; the match id is the file stem.
pub fn read_statsbomb(path: &Path) -> Result<Match> {
    let bytes = read_bytes(path)?;
    let raw: Vec<RawEvent> = serde_json::from_slice(&bytes).map_err(|e| json_error(path, &e))?;
    drop(bytes);
    let id = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut teams = Teams::default();
    let mut events = Vec::with_capacity(raw.len());
    let mut skipped = std::collections::BTreeMap::new();
    for (k, e) in raw.iter().enumerate() {
        let at = || format!("event {k}");
        let missing = |field: &str| parse_error(path, at(), format!("missing {field}"));
        let name = e
            .kind
            .as_ref()
            .and_then(|t| t.name.as_deref())
            .ok_or_else(|| missing("type.name"))?;
        let period = e.period.ok_or_else(|| missing("period"))?;
        if period == 0 {
            return Err(parse_error(path, at(), "period 0"));
        }
        let stamp = e.timestamp.as_deref().ok_or_else(|| missing("timestamp"))?;
        let time = parse_timestamp(stamp)
            .ok_or_else(|| parse_error(path, at(), format!("bad timestamp {stamp:?}")))?;
        let team_name = e
            .team
            .as_ref()
            .and_then(|t| t.name.as_deref())
            .ok_or_else(|| missing("team.name"))?;
        let too_many = || parse_error(path, at(), "more than 256 teams");
        // Teams are indexed by first appearance, the acting team before the possessing one.
        let team = teams.index(team_name).ok_or_else(too_many)?;
        let possession_team = match e.possession_team.as_ref().and_then(|t| t.name.as_deref()) {
            Some(n) => Some(teams.index(n).ok_or_else(too_many)?),
            None => None,
        };
        let Some(kind) = kind_of(e, name) else {
            *skipped.entry(name.to_string()).or_insert(0) += 1;
            continue;
        };
        let point = |loc: Option<&Vec<f64>>, field: &str| -> Result<Option<PitchPoint>> {
            match loc.map(Vec::as_slice) {
                None => Ok(None),
                Some([x, y, ..]) => Ok(RawPitch::STATSBOMB.normalise(*x, *y, true)),
                Some(short) => Err(parse_error(
                    path,
                    at(),
                    format!("{field} has {} coordinate(s), expected 2 or 3", short.len()),
                )),
            }
        };
        let start = point(e.location.as_ref(), "location")?;
        let end_location = match kind {
            EventKind::Pass { .. } => e.pass.as_ref().and_then(|p| p.end_location.as_ref()),
            EventKind::Carry => e.carry.as_ref().and_then(|c| c.end_location.as_ref()),
            EventKind::Shot => e.shot.as_ref().and_then(|s| s.end_location.as_ref()),
            _ => None,
        };
        let end = point(end_location, "end_location")?;
        let open_play = matches!(
            e.play_pattern.as_ref().and_then(|p| p.name.as_deref()),
            Some("Regular Play" | "From Counter")
        );
        events.push(Event {
            period,
            time,
            team,
            kind,
            start,
            end,
            possession: e.possession,
            possession_team,
            open_play,
        });
    }
    Ok(Match {
        id,
        source: Source::StatsBomb,
        teams: teams.into_names(),
        events,
        skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::parse_timestamp;

    #[test]
    fn timestamps() {
        let t = parse_timestamp("00:45:02.204").unwrap();
        assert!((t - 2702.204).abs() < 1e-9);
        assert!(parse_timestamp("01:00:00.000").is_some());
        for bad in [
            "",
            "12",
            "00:61:00.0",
            "00:00:60.5",
            "a:b:c",
            "00:00:01:00",
            "00:00:-1",
        ] {
            assert!(parse_timestamp(bad).is_none(), "{bad}");
        }
    }
}
