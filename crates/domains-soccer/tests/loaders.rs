//! The loaders on generated input: random StatsBomb-like event arrays and Metrica CSV / JSON
//! texts written to temporary files and read back (round trips of kinds, periods, teams,
//! times and normalised coordinates); malformed files (truncated, empty, non-numeric, wrong
//! column counts, missing fields) give `Error::Parse` naming the file and the position, never
//! a panic; unknown event types are counted in `skipped`; the Metrica direction rule is
//! invariant under a 180-degree rotation of the raw pitch; folder layouts.

mod common;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use proptest::prelude::*;
use serde_json::{Value, json};

use common::{TempDir, TempFile};
use domains_soccer::{
    Error, Event, EventKind, ExtractParams, Format, Match, Possession, PossessionEnd, Source,
    load_dir, match_files, metrica_games, pitch::LENGTH, pitch::WIDTH, possessions,
    read_metrica_csv, read_metrica_json, read_statsbomb, statsbomb_files,
};

const TOL: f64 = 1e-9;

/// The expected normalised point of a point `(u, v)` of the unit square in the acting team's
/// own attacking direction (`u` towards the opponent's goal, `v` from its left touchline).
fn expected_point(u: f64, v: f64) -> (f64, f64) {
    (u * LENGTH, (0.5 - v) * WIDTH)
}

fn close_to(actual: Option<domains_soccer::PitchPoint>, expected: Option<(f64, f64)>) -> bool {
    match (actual, expected) {
        (None, None) => true,
        (Some(a), Some((x, y))) => (a.x - x).abs() < TOL && (a.y - y).abs() < TOL,
        _ => false,
    }
}

/// The `Error::Parse` of `r`, checking it names `path`; panics (the test fails) otherwise.
fn parse_position(r: Result<Match, Error>, path: &Path) -> String {
    match r {
        Err(Error::Parse {
            path: p, position, ..
        }) => {
            assert_eq!(p, path, "the error names the file");
            position
        }
        Err(e) => panic!("expected a parse error, got {e}"),
        Ok(m) => panic!(
            "expected a parse error, got a match of {} events",
            m.events.len()
        ),
    }
}

fn is_line_column(position: &str) -> bool {
    let mut w = position.split(' ');
    matches!(
        (
            w.next(),
            w.next().map(str::parse::<usize>),
            w.next(),
            w.next().map(str::parse::<usize>),
            w.next()
        ),
        (Some("line"), Some(Ok(_)), Some("column"), Some(Ok(_)), None)
    )
}

// ---------------------------------------------------------------------------------------
// StatsBomb

const SB_TYPES: [&str; 16] = [
    "Pass",
    "Carry",
    "Shot",
    "Clearance",
    "Dispossessed",
    "Miscontrol",
    "Ball Recovery",
    "Interception",
    "Foul Committed",
    "Pressure",
    "Ball Receipt*",
    "Duel",
    "Half Start",
    "Goal Keeper",
    "Mystery Event",
    "Another Unknown",
];
const SB_TEAMS: [&str; 2] = ["Barcelona", "Deportivo Alavés"];

#[derive(Debug, Clone)]
struct SbGen {
    kind: usize,
    team: usize,
    location: Option<(f64, f64)>,
    end: (f64, f64),
    cross: bool,
    complete: bool,
    advantage: bool,
    open: bool,
    new_possession: bool,
    possession_team: usize,
    millis: u32,
}

fn sb_gen() -> impl Strategy<Value = SbGen> {
    (
        0..SB_TYPES.len(),
        0..2usize,
        prop::option::weighted(0.9, (0.0..=120.0f64, 0.0..=80.0f64)),
        (0.0..=120.0f64, 0.0..=80.0f64),
        any::<[bool; 5]>(),
        0..2usize,
        0u32..3_000_000,
    )
        .prop_map(
            |(kind, team, location, end, b, possession_team, millis)| SbGen {
                kind,
                team,
                location,
                end,
                cross: b[0],
                complete: b[1],
                advantage: b[2],
                open: b[3],
                new_possession: b[4],
                possession_team,
                millis,
            },
        )
}

/// The events as StatsBomb JSON values (periods: the first `split` events in period 1).
fn sb_json(events: &[SbGen], split: usize) -> Vec<Value> {
    let mut possession = 1;
    let mut possession_team = events.first().map_or(0, |g| g.possession_team);
    events
        .iter()
        .enumerate()
        .map(|(i, g)| {
            if g.new_possession {
                possession += 1;
                possession_team = g.possession_team;
            }
            let name = SB_TYPES[g.kind];
            let ms = g.millis;
            let mut e = json!({
                "id": format!("e{i}"),
                "index": i + 1,
                "period": if i < split { 1 } else { 2 },
                "timestamp": format!("{:02}:{:02}:{:02}.{:03}", ms / 3_600_000, ms / 60_000 % 60, ms / 1000 % 60, ms % 1000),
                "type": {"id": g.kind, "name": name},
                "team": {"id": g.team, "name": SB_TEAMS[g.team]},
                "possession": possession,
                "possession_team": {"id": possession_team, "name": SB_TEAMS[possession_team]},
                "play_pattern": {"id": 1, "name": if g.open { "Regular Play" } else { "From Throw In" }},
                "related_events": ["x", "y"],
            });
            if let Some((x, y)) = g.location {
                e["location"] = json!([x, y]);
            }
            let end = json!([g.end.0, g.end.1]);
            match name {
                "Pass" => {
                    let mut p = json!({"end_location": end, "length": 3.0, "height": {"name": "Ground Pass"}});
                    if g.cross {
                        p["cross"] = json!(true);
                    }
                    if !g.complete {
                        p["outcome"] = json!({"id": 9, "name": "Incomplete"});
                    }
                    e["pass"] = p;
                }
                "Carry" => e["carry"] = json!({"end_location": end}),
                "Shot" => {
                    e["shot"] = json!({"end_location": [g.end.0, g.end.1, 1.5], "statsbomb_xg": 0.1, "freeze_frame": [{"location": [1, 2]}]});
                }
                "Foul Committed" if g.advantage => e["foul_committed"] = json!({"advantage": true}),
                _ => {}
            }
            e
        })
        .collect()
}

fn sb_expected_kind(g: &SbGen) -> Option<EventKind> {
    Some(match SB_TYPES[g.kind] {
        "Pass" => EventKind::Pass {
            cross: g.cross,
            complete: g.complete,
        },
        "Carry" => EventKind::Carry,
        "Shot" => EventKind::Shot,
        "Clearance" => EventKind::Clearance,
        "Dispossessed" | "Miscontrol" => EventKind::BallLost,
        "Ball Recovery" | "Interception" => EventKind::Recovery,
        "Foul Committed" if g.advantage => EventKind::Other,
        "Foul Committed" => EventKind::Foul,
        "Mystery Event" | "Another Unknown" => return None,
        _ => EventKind::Other,
    })
}

fn write_json(name: &str, value: &Value) -> TempFile {
    TempFile::new(
        name,
        serde_json::to_string(value).expect("serializes").as_bytes(),
    )
}

/// Checks the invariants every extracted possession satisfies.
fn check_possessions(poss: &[Possession]) {
    for (i, p) in poss.iter().enumerate() {
        assert_eq!(p.index, i);
        assert!(!p.actions.is_empty());
        assert!(p.start.on_pitch());
        for (k, a) in p.actions.iter().enumerate() {
            assert!(a.from.on_pitch() && a.to.on_pitch(), "{a:?}");
            if a.kind == domains_soccer::ActionKind::Shot {
                assert_eq!(k + 1, p.actions.len(), "a shot is the last action");
                assert_eq!(p.end, PossessionEnd::Shot);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Generated StatsBomb arrays round-trip: kinds, periods, times, teams (first
    /// appearance), possessions, open play, coordinates; unknown types are skipped and
    /// counted; the extraction's possessions are on the pitch.
    #[test]
    fn statsbomb_round_trips(events in prop::collection::vec(sb_gen(), 0..80), split_frac in 0.0f64..=1.0) {
        let split = (split_frac * events.len() as f64) as usize;
        let values = sb_json(&events, split);
        let file = write_json("sb.json", &Value::Array(values.clone()));
        let m = read_statsbomb(file.path()).expect("a generated file loads");
        prop_assert_eq!(m.source, Source::StatsBomb);
        prop_assert!(m.id.ends_with("sb"));
        let mut teams: Vec<&str> = Vec::new();
        for v in &values {
            for t in [&v["team"]["name"], &v["possession_team"]["name"]] {
                let t = t.as_str().expect("a name");
                if !teams.contains(&t) {
                    teams.push(t);
                }
            }
        }
        prop_assert_eq!(&m.teams, &teams);
        let mut skipped = BTreeMap::new();
        let mut actual = m.events.iter();
        for (g, v) in events.iter().zip(&values) {
            let Some(kind) = sb_expected_kind(g) else {
                *skipped.entry(SB_TYPES[g.kind].to_string()).or_insert(0) += 1;
                continue;
            };
            let e: &Event = actual.next().expect("one event per known type");
            prop_assert_eq!(e.kind, kind);
            prop_assert_eq!(u64::from(e.period), v["period"].as_u64().unwrap());
            prop_assert!((e.time - f64::from(g.millis) / 1000.0).abs() < TOL);
            prop_assert_eq!(m.teams[usize::from(e.team)].as_str(), SB_TEAMS[g.team]);
            prop_assert_eq!(e.possession.map(u64::from), v["possession"].as_u64());
            prop_assert_eq!(
                e.possession_team.map(|t| m.teams[usize::from(t)].as_str()),
                v["possession_team"]["name"].as_str()
            );
            prop_assert_eq!(e.open_play, g.open);
            let start = g.location.map(|(x, y)| expected_point(x / 120.0, y / 80.0));
            prop_assert!(close_to(e.start, start), "{:?} vs {:?}", e.start, start);
            let end = matches!(kind, EventKind::Pass { .. } | EventKind::Carry | EventKind::Shot)
                .then(|| expected_point(g.end.0 / 120.0, g.end.1 / 80.0));
            prop_assert!(close_to(e.end, end), "{:?} vs {:?}", e.end, end);
        }
        prop_assert!(actual.next().is_none());
        prop_assert_eq!(&m.skipped, &skipped);
        let (poss, stats) = possessions(&m, &ExtractParams::default());
        check_possessions(&poss);
        prop_assert_eq!(stats.possessions, poss.len());
    }

    /// Truncated StatsBomb files are parse errors at a line and column.
    #[test]
    fn truncated_statsbomb_is_a_parse_error(events in prop::collection::vec(sb_gen(), 1..20), cut in 0.0f64..1.0) {
        let text = serde_json::to_string(&Value::Array(sb_json(&events, events.len()))).unwrap();
        let n = (cut * text.len() as f64) as usize;
        let file = TempFile::new("sb-cut.json", &text.as_bytes()[..n]);
        let position = parse_position(read_statsbomb(file.path()), file.path());
        prop_assert!(is_line_column(&position), "{}", position);
    }

    /// A missing required field is a parse error at its event; a wrong type at a line and
    /// column.
    #[test]
    fn statsbomb_field_errors(events in prop::collection::vec(sb_gen(), 1..20), pick in any::<prop::sample::Index>(), field in 0..4usize) {
        let mut values = sb_json(&events, events.len());
        let k = pick.index(values.len());
        let name = ["type", "team", "period", "timestamp"][field];
        values[k].as_object_mut().unwrap().remove(name);
        let file = write_json("sb-missing.json", &Value::Array(values.clone()));
        let position = parse_position(read_statsbomb(file.path()), file.path());
        prop_assert_eq!(position, format!("event {k}"));
        let mut values = sb_json(&events, events.len());
        values[k]["period"] = json!("second half");
        let file = write_json("sb-type.json", &Value::Array(values));
        let position = parse_position(read_statsbomb(file.path()), file.path());
        prop_assert!(is_line_column(&position), "{}", position);
    }
}

#[test]
fn statsbomb_malformed_files() {
    for (text, expect) in [
        ("", "line 1 column 0"),
        ("   ", "line 1 column 3"),
        ("{\"a\": 1}", "line 1 column 0"),
        ("[1, 2]", "line 1 column 2"),
        (
            "[{\"type\": {\"name\": \"Pass\"}, \"period\": 1, \"timestamp\": \"00:00:01.000\", \"team\": {\"name\": \"A\"}, \"location\": [1]}]",
            "event 0",
        ),
        (
            "[{\"type\": {\"name\": \"Pass\"}, \"period\": 0, \"timestamp\": \"00:00:01.000\", \"team\": {\"name\": \"A\"}}]",
            "event 0",
        ),
        (
            "[{\"type\": {\"name\": \"Pass\"}, \"period\": 1, \"timestamp\": \"1 minute\", \"team\": {\"name\": \"A\"}}]",
            "event 0",
        ),
        (
            "[{\"type\": {\"id\": 30}, \"period\": 1, \"timestamp\": \"00:00:01.000\", \"team\": {\"name\": \"A\"}}]",
            "event 0",
        ),
    ] {
        let file = TempFile::new("sb-bad.json", text.as_bytes());
        let position = parse_position(read_statsbomb(file.path()), file.path());
        if expect.starts_with("line") {
            assert!(is_line_column(&position), "{text:?}: {position}");
        } else {
            assert_eq!(position, expect, "{text:?}");
        }
    }
    // A missing file is an I/O error naming it.
    let missing = common::temp_path("absent.json");
    assert!(matches!(read_statsbomb(&missing), Err(Error::Io { path, .. }) if path == missing));
    // An empty array is a match without events.
    let file = TempFile::new("sb-empty-array.json", b"[]");
    let m = read_statsbomb(file.path()).unwrap();
    assert!(m.events.is_empty() && m.teams.is_empty());
}

// ---------------------------------------------------------------------------------------
// Metrica

/// Generated row types: (Type, Subtype as in the CSV, expected kind; `None` = unknown).
const M_TYPES: [(&str, &str, Option<EventKind>); 19] = [
    (
        "PASS",
        "",
        Some(EventKind::Pass {
            cross: false,
            complete: true,
        }),
    ),
    (
        "PASS",
        "CROSS",
        Some(EventKind::Pass {
            cross: true,
            complete: true,
        }),
    ),
    (
        "PASS",
        "HEAD",
        Some(EventKind::Pass {
            cross: false,
            complete: true,
        }),
    ),
    (
        "PASS",
        "GOAL KICK",
        Some(EventKind::Pass {
            cross: false,
            complete: true,
        }),
    ),
    ("PASS", "HEAD-CLEARANCE", Some(EventKind::Clearance)),
    ("SHOT", "ON TARGET-GOAL", Some(EventKind::Shot)),
    (
        "BALL LOST",
        "INTERCEPTION",
        Some(EventKind::Pass {
            cross: false,
            complete: false,
        }),
    ),
    (
        "BALL LOST",
        "CROSS-INTERCEPTION",
        Some(EventKind::Pass {
            cross: true,
            complete: false,
        }),
    ),
    ("BALL LOST", "THEFT", Some(EventKind::BallLost)),
    ("BALL LOST", "CLEARANCE", Some(EventKind::Clearance)),
    ("RECOVERY", "INTERCEPTION", Some(EventKind::Recovery)),
    ("BALL OUT", "", Some(EventKind::BallOut)),
    ("BALL OUT", "CLEARANCE", Some(EventKind::Clearance)),
    ("SET PIECE", "THROW IN", Some(EventKind::SetPiece)),
    ("CHALLENGE", "GROUND-FAULT-WON", Some(EventKind::Foul)),
    ("CHALLENGE", "AERIAL-LOST", Some(EventKind::Other)),
    ("FAULT RECEIVED", "", Some(EventKind::Foul)),
    ("CARD", "YELLOW", Some(EventKind::Other)),
    ("MYSTERY", "X", None),
];
const SHOT: usize = 5;
const M_TEAMS: [&str; 2] = ["Home", "Away"];

/// One generated row, its points in the acting team's own direction (`u` towards the
/// opponent's goal, `v` from the team's left touchline; slightly beyond `[0, 1]` at times, as
/// Metrica records balls leaving the pitch).
#[derive(Debug, Clone)]
struct MGen {
    kind: usize,
    team: usize,
    start: Option<(f64, f64)>,
    end: Option<(f64, f64)>,
}

fn m_gen() -> impl Strategy<Value = MGen> {
    let point = (-0.03..=1.03f64, -0.03..=1.03f64);
    (
        0..M_TYPES.len(),
        0..2usize,
        prop::option::weighted(0.9, point.clone()),
        prop::option::weighted(0.8, point),
    )
        .prop_map(|(kind, team, start, end)| {
            let mut g = MGen {
                kind,
                team,
                start,
                end,
            };
            if kind == SHOT {
                // Shots are taken in the opponent's half (the direction rule relies on it).
                g.start = Some(
                    g.start
                        .map_or((0.8, 0.5), |(u, v)| (0.6 + 0.4 * u.clamp(0.0, 1.0), v)),
                );
            }
            g
        })
}

/// A generated game: periods of rows, and whether team 0 attacks towards raw `x = 1` in
/// period 1 (teams swap ends at half time). Each period starts with a shot of team 0, so
/// that the direction rule has evidence.
#[derive(Debug, Clone)]
struct MGame {
    periods: Vec<Vec<MGen>>,
    home_attacks_positive: bool,
}

fn m_game() -> impl Strategy<Value = MGame> {
    (
        prop::collection::vec(prop::collection::vec(m_gen(), 0..40), 1..=2),
        any::<bool>(),
    )
        .prop_map(|(mut periods, home_attacks_positive)| {
            for rows in &mut periods {
                rows.insert(
                    0,
                    MGen {
                        kind: SHOT,
                        team: 0,
                        start: Some((0.9, 0.4)),
                        end: Some((1.0, 0.5)),
                    },
                );
            }
            MGame {
                periods,
                home_attacks_positive,
            }
        })
}

/// A raw row: type, subtype, team, period, time, raw start and end (`NaN` when missing).
struct RawRow {
    kind: &'static str,
    subtype: &'static str,
    team: &'static str,
    period: u8,
    time: f64,
    start: (f64, f64),
    end: (f64, f64),
}

impl MGame {
    /// Whether `team` attacks towards raw `x = 1` in `period` (1-based).
    fn positive(&self, team: usize, period: usize) -> bool {
        (team == 0) == self.home_attacks_positive ^ (period % 2 == 0)
    }

    /// The raw rows; `rotate` turns every raw coordinate by 180 degrees.
    fn raw(&self, rotate: bool) -> Vec<RawRow> {
        let mut out = Vec::new();
        let mut time = 0.04;
        for (p, rows) in self.periods.iter().enumerate() {
            for g in rows {
                let to_raw = |q: Option<(f64, f64)>| {
                    q.map_or((f64::NAN, f64::NAN), |(u, v)| {
                        let (x, y) = if self.positive(g.team, p + 1) {
                            (u, v)
                        } else {
                            (1.0 - u, 1.0 - v)
                        };
                        if rotate { (1.0 - x, 1.0 - y) } else { (x, y) }
                    })
                };
                out.push(RawRow {
                    kind: M_TYPES[g.kind].0,
                    subtype: M_TYPES[g.kind].1,
                    team: M_TEAMS[g.team],
                    period: u8::try_from(p + 1).expect("two periods"),
                    time,
                    start: to_raw(g.start),
                    end: to_raw(g.end),
                });
                time += 1.28;
            }
        }
        out
    }

    fn csv(&self, rotate: bool) -> String {
        let mut s = String::from(
            "Team,Type,Subtype,Period,Start Frame,Start Time [s],End Frame,End Time [s],From,To,Start X,Start Y,End X,End Y\n",
        );
        for r in self.raw(rotate) {
            let frame = (r.time * 25.0).round();
            writeln!(
                s,
                "{},{},{},{},{frame},{},{},{},Player1,,{},{},{},{}",
                r.team,
                r.kind,
                r.subtype,
                r.period,
                r.time,
                frame + 10.0,
                r.time + 0.4,
                r.start.0,
                r.start.1,
                r.end.0,
                r.end.1
            )
            .expect("writes to a string");
        }
        s
    }

    fn json(&self, rotate: bool) -> Value {
        let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        let data: Vec<Value> = self
            .raw(rotate)
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let subs: Vec<Value> = r
                    .subtype
                    .split('-')
                    .filter(|s| !s.is_empty())
                    .map(|s| json!({"name": s, "id": 1}))
                    .collect();
                let subtypes = match subs.len() {
                    0 => Value::Null,
                    1 if i % 2 == 0 => subs[0].clone(),
                    _ => Value::Array(subs),
                };
                json!({
                    "index": i + 1,
                    "team": {"name": r.team, "id": r.team},
                    "type": {"name": r.kind, "id": 1},
                    "subtypes": subtypes,
                    "period": r.period,
                    "start": {"frame": 1, "time": r.time, "x": num(r.start.0), "y": num(r.start.1)},
                    "end": {"frame": 2, "time": r.time + 0.4, "x": num(r.end.0), "y": num(r.end.1)},
                    "from": {"name": "Player 1", "id": "P1"},
                    "to": null,
                })
            })
            .collect();
        json!({"data": data, "metadata": {"period": 2}})
    }

    /// Checks a loaded match against the generated rows.
    fn check(&self, m: &Match) {
        assert_eq!(m.source, Source::Metrica);
        let mut teams: Vec<String> = Vec::new();
        let mut skipped = BTreeMap::new();
        let mut actual = m.events.iter();
        let mut period_start = 0.04;
        let mut time = 0.04;
        for (p, rows) in self.periods.iter().enumerate() {
            for (k, g) in rows.iter().enumerate() {
                if k == 0 {
                    period_start = time;
                }
                let name = M_TEAMS[g.team].to_string();
                if !teams.contains(&name) {
                    teams.push(name);
                }
                let (kind_name, _, kind) = M_TYPES[g.kind];
                let Some(kind) = kind else {
                    *skipped.entry(kind_name.to_string()).or_insert(0) += 1;
                    time += 1.28;
                    continue;
                };
                let e = actual.next().expect("one event per known row");
                assert_eq!(e.kind, kind, "row {k} of period {}", p + 1);
                assert_eq!(usize::from(e.period), p + 1);
                assert_eq!(m.teams[usize::from(e.team)], M_TEAMS[g.team]);
                assert!(
                    (e.time - (time - period_start)).abs() < 1e-6,
                    "{} vs {}",
                    e.time,
                    time - period_start
                );
                let start = g.start.map(|(u, v)| expected_point(u, v));
                let end = g.end.map(|(u, v)| expected_point(u, v));
                assert!(close_to(e.start, start), "{:?} vs {start:?}", e.start);
                assert!(close_to(e.end, end), "{:?} vs {end:?}", e.end);
                if kind == EventKind::Shot {
                    // Both halves: every team's attack maps to +x.
                    assert!(e.start.is_some_and(|q| q.x > LENGTH / 2.0));
                }
                time += 1.28;
            }
        }
        assert!(actual.next().is_none());
        assert_eq!(m.teams, teams);
        assert_eq!(m.skipped, skipped);
        // Derived possessions: every event after the first opening has one, and a
        // possession's open-play flag is constant.
        let mut flags: BTreeMap<u32, bool> = BTreeMap::new();
        for e in &m.events {
            if let Some(n) = e.possession {
                assert!(e.possession_team.is_some());
                assert_eq!(*flags.entry(n).or_insert(e.open_play), e.open_play);
            }
        }
    }
}

fn same_possessions(a: &[Possession], b: &[Possession]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(p, q)| {
            p.team == q.team
                && p.period == q.period
                && p.end == q.end
                && p.index == q.index
                && p.start.distance(q.start) < TOL
                && p.actions.len() == q.actions.len()
                && p.actions.iter().zip(&q.actions).all(|(x, y)| {
                    x.kind == y.kind && x.from.distance(y.from) < TOL && x.to.distance(y.to) < TOL
                })
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Generated Metrica CSV and JSON files round-trip (kinds, periods, teams, times,
    /// coordinates normalised to each team's attacking direction in both halves, unknown
    /// types skipped), both formats give the same match, and the extraction's possessions
    /// are on the pitch.
    #[test]
    fn metrica_round_trips(game in m_game()) {
        let csv = TempFile::new("m.csv", game.csv(false).as_bytes());
        let a = read_metrica_csv(csv.path(), "Sample_Game_9").expect("a generated CSV loads");
        prop_assert_eq!(a.id.as_str(), "Sample_Game_9");
        game.check(&a);
        let json = write_json("m.json", &game.json(false));
        let b = read_metrica_json(json.path(), "Sample_Game_9").expect("a generated JSON loads");
        game.check(&b);
        prop_assert_eq!(a.events.len(), b.events.len());
        let (pa, _) = possessions(&a, &ExtractParams::default());
        let (pb, _) = possessions(&b, &ExtractParams::default());
        check_possessions(&pa);
        prop_assert!(same_possessions(&pa, &pb));
    }

    /// A game and its copy with every raw coordinate rotated by 180 degrees (the teams'
    /// ends swapped) give the same events and possessions.
    #[test]
    fn metrica_rotation_invariance(game in m_game()) {
        for format in 0..2 {
            let read = |rotate: bool| {
                if format == 0 {
                    let f = TempFile::new("rot.csv", game.csv(rotate).as_bytes());
                    read_metrica_csv(f.path(), "g").unwrap()
                } else {
                    let f = write_json("rot.json", &game.json(rotate));
                    read_metrica_json(f.path(), "g").unwrap()
                }
            };
            let (a, b) = (read(false), read(true));
            prop_assert_eq!(a.events.len(), b.events.len());
            for (x, y) in a.events.iter().zip(&b.events) {
                prop_assert_eq!(x.kind, y.kind);
                prop_assert_eq!((x.period, x.team, x.possession, x.open_play), (y.period, y.team, y.possession, y.open_play));
                prop_assert!(close_to(y.start, x.start.map(|p| (p.x, p.y))));
                prop_assert!(close_to(y.end, x.end.map(|p| (p.x, p.y))));
            }
            let (pa, sa) = possessions(&a, &ExtractParams::default());
            let (pb, sb) = possessions(&b, &ExtractParams::default());
            prop_assert!(same_possessions(&pa, &pb));
            prop_assert_eq!(sa.possessions, sb.possessions);
            prop_assert_eq!(sa.action_mix, sb.action_mix);
        }
    }

    /// Malformed CSV: a wrong column count, a non-numeric number or a bad period on a line
    /// is a parse error at that line.
    #[test]
    fn metrica_csv_line_errors(game in m_game(), pick in any::<prop::sample::Index>(), how in 0..5usize) {
        let text = game.csv(false);
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let k = 1 + pick.index(lines.len() - 1);
        let mut f: Vec<String> = lines[k].split(',').map(str::to_string).collect();
        match how {
            0 => { f.pop(); }
            1 => f.push("extra".into()),
            2 => f[10] = "0.5x".into(),
            3 => f[3] = ["0", "x", "-1", "300", ""][k % 5].into(),
            _ => f[5] = "NaN".into(),
        }
        lines[k] = f.join(",");
        let file = TempFile::new("m-bad.csv", lines.join("\n").as_bytes());
        let position = parse_position(read_metrica_csv(file.path(), "g"), file.path());
        prop_assert_eq!(position, format!("line {}", k + 1));
    }

    /// Truncated CSV: never a panic; a cut that leaves the last line short of columns (or
    /// the header incomplete) is a parse error at that line.
    #[test]
    fn truncated_metrica_csv(game in m_game(), cut in 0.0f64..1.0) {
        let text = game.csv(false);
        let n = (cut * text.len() as f64) as usize;
        let cut_text = &text[..n];
        let file = TempFile::new("m-cut.csv", cut_text.as_bytes());
        let r = read_metrica_csv(file.path(), "g");
        let last = cut_text.rsplit('\n').next().unwrap_or("");
        let lines = cut_text.split('\n').count();
        if !last.trim().is_empty() && last.split(',').count() < 14 {
            prop_assert_eq!(parse_position(r, file.path()), format!("line {lines}"));
        } else if cut_text.trim().is_empty() {
            prop_assert_eq!(parse_position(r, file.path()), "line 1".to_string());
        } else {
            let fine = matches!(r, Ok(_) | Err(Error::Parse { .. }));
            prop_assert!(fine, "an I/O or other error");
        }
    }

    /// Truncated or malformed Metrica JSON: parse errors at a line and column, or at the
    /// event lacking a required field.
    #[test]
    fn metrica_json_errors(game in m_game(), cut in 0.0f64..1.0, pick in any::<prop::sample::Index>(), field in 0..3usize) {
        let value = game.json(false);
        let text = serde_json::to_string(&value).unwrap();
        let n = (cut * text.len() as f64) as usize;
        let file = TempFile::new("m-cut.json", &text.as_bytes()[..n]);
        let position = parse_position(read_metrica_json(file.path(), "g"), file.path());
        prop_assert!(is_line_column(&position), "{}", position);
        let mut value = value;
        let data = value["data"].as_array_mut().unwrap();
        let k = pick.index(data.len());
        let obj = data[k].as_object_mut().unwrap();
        match field {
            0 => { obj.remove("team"); }
            1 => { obj.remove("type"); }
            _ => { obj.insert("start".into(), json!({"x": 0.5, "y": 0.5})); }
        }
        let file = write_json("m-missing.json", &value);
        let position = parse_position(read_metrica_json(file.path(), "g"), file.path());
        prop_assert_eq!(position, format!("event {k}"));
    }
}

#[test]
fn metrica_malformed_files() {
    let header = "Team,Type,Subtype,Period,Start Frame,Start Time [s],End Frame,End Time [s],From,To,Start X,Start Y,End X,End Y";
    for (text, expect) in [
        (String::new(), "line 1"),
        ("\n\n".to_string(), "line 1"),
        ("Team,Type\n".to_string(), "line 1"),
        (
            format!("{header}\nHome,PASS,,1,1,0.04,3,0.12,P1,P2,0.4,0.4,0.5\n"),
            "line 2",
        ),
        (
            format!("{header}\r\n\r\nHome,PASS,,1,1,0.04,3,0.12,P1,P2,0.4,0.4,0.5,abc\r\n"),
            "line 3",
        ),
        (
            format!("{header}\n,PASS,,1,1,0.04,3,0.12,P1,P2,0.4,0.4,0.5,0.5\n"),
            "line 2",
        ),
    ] {
        let file = TempFile::new("m-bad.csv", text.as_bytes());
        assert_eq!(
            parse_position(read_metrica_csv(file.path(), "g"), file.path()),
            expect,
            "{text:?}"
        );
    }
    // Not UTF-8 on line 3.
    let mut bytes =
        format!("{header}\nHome,PASS,,1,1,0.04,3,0.12,P1,P2,0.4,0.4,0.5,0.5\nHome,PA").into_bytes();
    bytes.extend([0xff, 0xfe, b'\n']);
    let file = TempFile::new("m-utf8.csv", &bytes);
    assert_eq!(
        parse_position(read_metrica_csv(file.path(), "g"), file.path()),
        "line 3"
    );
    // A header alone (with a byte-order mark) is a match without events.
    let file = TempFile::new("m-header.csv", format!("\u{feff}{header}\n").as_bytes());
    let m = read_metrica_csv(file.path(), "g").unwrap();
    assert!(m.events.is_empty());
    // JSON without a data array, and an empty data array.
    for (text, ok) in [
        ("{\"metadata\": {}}", false),
        ("{\"data\": []}", true),
        ("[]", false),
        ("", false),
    ] {
        let file = TempFile::new("m-top.json", text.as_bytes());
        let r = read_metrica_json(file.path(), "g");
        assert_eq!(r.is_ok(), ok, "{text:?}");
        if !ok {
            let position = parse_position(r, file.path());
            assert!(
                position == "top level" || is_line_column(&position),
                "{text:?}: {position}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// Folders

#[test]
fn folder_layouts() {
    let sb_file = b"[{\"type\": {\"name\": \"Pass\"}, \"period\": 1, \"timestamp\": \"00:00:01.000\", \"team\": {\"name\": \"A\"}, \"location\": [60, 40], \"pass\": {\"end_location\": [70, 40]}, \"possession\": 1, \"possession_team\": {\"name\": \"A\"}, \"play_pattern\": {\"name\": \"Regular Play\"}}]";
    // dir/*.json, dir/events/*.json and dir/data/events/*.json; other files are ignored.
    for sub in ["", "events", "data/events"] {
        let tmp = TempDir::new("layout");
        let dir = tmp.path().join(sub);
        std::fs::create_dir_all(&dir).unwrap();
        for id in ["303", "1001", "22"] {
            std::fs::write(dir.join(format!("{id}.json")), sb_file).unwrap();
        }
        std::fs::write(dir.join("notes.txt"), "x").unwrap();
        std::fs::create_dir_all(dir.join("sub.json")).unwrap();
        let files = statsbomb_files(tmp.path()).unwrap();
        let ids: Vec<&str> = files.iter().map(|f| f.id.as_str()).collect();
        assert_eq!(ids, ["1001", "22", "303"], "sorted by file name ({sub})");
        assert!(files.iter().all(|f| f.format == Format::StatsBomb));
        let matches: Vec<Match> = load_dir(tmp.path()).unwrap().map(Result::unwrap).collect();
        assert_eq!(matches.len(), 3);
        assert_eq!(matches[0].id, "1001");
        let (poss, _) = possessions(&matches[0], &ExtractParams::default());
        assert_eq!(poss.len(), 1);
    }
    // An empty folder is a layout error.
    let tmp = TempDir::new("empty");
    assert!(matches!(
        statsbomb_files(tmp.path()),
        Err(Error::Layout { .. })
    ));
    assert!(matches!(load_dir(tmp.path()), Err(Error::Layout { .. })));
    assert!(matches!(
        metrica_games(tmp.path()),
        Err(Error::Layout { .. })
    ));
    // A missing folder is an I/O error.
    assert!(matches!(
        load_dir(&tmp.path().join("absent")),
        Err(Error::Io { .. })
    ));
    // Metrica: Sample_Game_N folders sorted by N, CSV preferred, JSON otherwise.
    let tmp = TempDir::new("metrica");
    let header = "Team,Type,Subtype,Period,Start Frame,Start Time [s],End Frame,End Time [s],From,To,Start X,Start Y,End X,End Y\nHome,SHOT,,1,1,0.04,3,0.12,P1,,0.9,0.4,1.0,0.5\n";
    for n in [10, 2] {
        let d = tmp.path().join(format!("Sample_Game_{n}"));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(format!("Sample_Game_{n}_RawEventsData.csv")), header).unwrap();
        std::fs::write(
            d.join(format!("Sample_Game_{n}_events.json")),
            "{\"data\": []}",
        )
        .unwrap();
    }
    let d = tmp.path().join("Sample_Game_3");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("Sample_Game_3_events.json"), "{\"data\": []}").unwrap();
    std::fs::create_dir_all(tmp.path().join("Other")).unwrap();
    let files = match_files(tmp.path()).unwrap();
    let got: Vec<(&str, Format)> = files.iter().map(|f| (f.id.as_str(), f.format)).collect();
    assert_eq!(
        got,
        [
            ("Sample_Game_2", Format::MetricaCsv),
            ("Sample_Game_3", Format::MetricaJson),
            ("Sample_Game_10", Format::MetricaCsv)
        ]
    );
    let ms: Vec<Match> = load_dir(tmp.path()).unwrap().map(Result::unwrap).collect();
    assert_eq!(
        ms.iter().map(|m| m.events.len()).collect::<Vec<_>>(),
        [1, 0, 1]
    );
    // A game folder without an event file is a layout error.
    std::fs::create_dir_all(tmp.path().join("Sample_Game_4")).unwrap();
    assert!(matches!(
        metrica_games(tmp.path()),
        Err(Error::Layout { .. })
    ));
}

/// A hand-written Metrica sequence: derived possessions, open play, implied carries, ends.
#[test]
fn metrica_possessions_by_hand() {
    use domains_soccer::ActionKind::{Dribble, Pass, Shot};
    let rows = [
        "Away,SET PIECE,KICK OFF,1,1,0.04,1,0.04,P19,,NaN,NaN,NaN,NaN",
        "Away,PASS,,1,1,0.04,3,0.12,P19,P21,0.5,0.5,0.6,0.4",
        "Away,BALL LOST,INTERCEPTION,1,3,0.12,9,0.36,P21,,0.6,0.4,0.8,0.3",
        "Home,RECOVERY,INTERCEPTION,1,9,0.36,9,0.36,P1,,0.8,0.3,NaN,NaN",
        "Home,PASS,,1,9,0.36,20,0.8,P1,P2,0.8,0.3,0.7,0.5",
        "Home,PASS,,1,30,1.2,40,1.6,P2,P3,0.6,0.5,0.4,0.5",
        "Home,SHOT,,1,60,2.4,70,2.8,P3,,0.1,0.5,0.0,0.5",
        "Away,RECOVERY,SAVED,1,70,2.8,70,2.8,P25,,0.02,0.5,NaN,NaN",
        "Away,PASS,,1,80,3.2,90,3.6,P25,P20,0.05,0.5,0.3,0.2",
        "Away,BALL OUT,,1,90,3.6,99,3.96,P20,,0.3,0.2,0.3,-0.02",
        "Home,SET PIECE,THROW IN,1,200,8.0,200,8.0,P4,,NaN,NaN,NaN,NaN",
        "Home,PASS,,1,200,8.0,210,8.4,P4,P5,0.3,1.0,0.4,0.9",
        "Away,CHALLENGE,GROUND-FAULT-WON,1,220,8.8,220,8.8,P22,,0.4,0.9,NaN,NaN",
        "Away,SET PIECE,FREE KICK,1,300,12.0,300,12.0,P22,,NaN,NaN,NaN,NaN",
    ];
    let text = format!(
        "Team,Type,Subtype,Period,Start Frame,Start Time [s],End Frame,End Time [s],From,To,Start X,Start Y,End X,End Y\n{}\n",
        rows.join("\n")
    );
    let file = TempFile::new("m-hand.csv", text.as_bytes());
    let m = read_metrica_csv(file.path(), "hand").unwrap();
    assert_eq!(m.teams, ["Away", "Home"]);
    let numbers: Vec<Option<u32>> = m.events.iter().map(|e| e.possession).collect();
    let expected: Vec<Option<u32>> = [1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 4, 4, 4, 5]
        .map(Some)
        .to_vec();
    assert_eq!(numbers, expected);
    let open: Vec<bool> = m.events.iter().map(|e| e.open_play).collect();
    let t = true;
    let f = false;
    assert_eq!(open, [f, f, f, t, t, t, t, t, t, t, f, f, f, f]);
    // Home shoots at raw x = 0.1: it attacks towards x = 0, so its recovery at raw (0.8, 0.3)
    // is 21 m from its own goal line, 13.6 m to its right.
    assert!(close_to(m.events[3].start, Some((21.0, -13.6))));
    let (poss, stats) = possessions(&m, &ExtractParams::default());
    let kinds: Vec<Vec<domains_soccer::ActionKind>> = poss
        .iter()
        .map(|p| p.actions.iter().map(|a| a.kind).collect())
        .collect();
    assert_eq!(
        kinds,
        [vec![Pass, Dribble, Pass, Dribble, Shot], vec![Pass]]
    );
    assert_eq!(
        poss.iter()
            .map(|p| (p.team.as_str(), p.end))
            .collect::<Vec<_>>(),
        [
            ("Home", PossessionEnd::Shot),
            ("Away", PossessionEnd::Stoppage)
        ]
    );
    assert_eq!(stats.implied_carries, 2);
    assert_eq!(stats.dropped.set_piece_possessions, 2);
    assert_eq!(stats.dropped.not_open_play, 3);
}
