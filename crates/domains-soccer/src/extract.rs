//! Single-possession open-play sequences of ball actions ([`possessions`]), the
//! demonstrations of thesis ch. 5.
//!
//! # What a possession is
//! The extraction walks a [`Match`]'s events once, in order, and groups them by possession:
//! the provider's number for StatsBomb (`possession` with `possession_team`), the number the
//! Metrica loader derives ([`crate::loader::derive_possessions`]). Events without a
//! possession are ignored. Within a possession only the **ball actions of the team in
//! possession** count; the other team's events inside it (StatsBomb records pressures,
//! duels, blocks, failed interceptions and most clearances inside the attacker's possession)
//! are ignored, apart from the stoppages below.
//!
//! Ball actions and their [`ActionKind`]: a pass ([`EventKind::Pass`], `Cross` if marked a
//! cross), a carry (`Dribble`), a shot, a clearance (`Clear`). Each action goes from the
//! event's start to its end, already in the possessing team's frame ([`crate::pitch`]).
//!
//! # What is kept ("open play")
//! Only ball actions of events marked [`Event::open_play`]: for StatsBomb the possessions
//! whose `play_pattern` is "Regular Play" or "From Counter", for Metrica the possessions that
//! did not open with a set piece. So a possession that began with a throw-in, free kick,
//! corner, goal kick, kick-off (or, for StatsBomb, a goalkeeper's distribution, "From
//! Keeper") is left out **whole**: its first action is a dead-ball restart from a prescribed
//! spot, and its later actions follow a rehearsed routine rather than the open-play decisions
//! the thesis models ("single possession open plays"). They are counted in
//! [`Dropped::set_piece_possessions`] and [`Dropped::not_open_play`].
//!
//! # Where a sequence ends ([`PossessionEnd`])
//! A sequence is closed, and emitted if it has at least [`ExtractParams::min_actions`] (and at
//! most [`ExtractParams::max_actions`]) actions:
//! - `Shot`: at the possessing team's first shot, which is its last action;
//! - `Lost`: at the possessing team's incomplete pass (the pass is its last action) or its
//!   `BallLost` (dispossessed, miscontrol, theft);
//! - `Stoppage`: at a foul, a ball out of play or a set piece, by either team;
//! - `PeriodEnd`: when the period (or the data) ends.
//!
//! When the possession number changes while a sequence is open (nothing above closed it), the
//! events from there on decide, up to the first that is not [`EventKind::Other`]: a set piece,
//! foul or ball out gives `Stoppage`; a ball action, recovery or ball lost of the other team
//! (or any ball lost) gives `Lost`; a new period gives `PeriodEnd`. If it is the same team's
//! ball action or recovery, the provider has only **renumbered** the possession: StatsBomb's
//! `15986.json` starts a new possession number of the same team 91 times (35 times inside
//! "Regular Play", up to eight times in 20 s of uninterrupted passing, with no event of the
//! other team in between), `barcelona_alaves.json` 55 times. Then the sequence goes on under
//! the new number ([`ExtractStats::renumbered_continued`]) if that event is open play and the
//! other team made no ball action or recovery since the sequence's last action; if it did
//! (or the new number is the other team's), the sequence ends with `Lost`; if that event is
//! a restart (not open play), with `Stoppage`.
//!
//! After a sequence closed inside a possession (the team lost the ball but the provider kept
//! the possession because it won it straight back, or a blocked shot came back to it), the
//! team's later ball actions in the same possession start a new sequence.
//!
//! # Actions, coordinates, carries
//! - An action whose start is missing, or whose end is missing (except a clearance or a
//!   shot), is skipped ([`Dropped::missing_coordinates`]), and the chain is broken there (no
//!   implied carry bridges it). An incomplete pass or a shot without a start still ends the
//!   sequence (`Lost`; `Stoppage` for the shot, whose decision cannot be placed).
//! - A clearance without an end takes the start of the next event of the period that is not
//!   [`EventKind::Other`] and has a start point (where the ball went next; other events, such
//!   as StatsBomb's pressures, are located at the player, not the ball), rotated into the
//!   possessing team's frame if the other team made it
//!   ([`ExtractStats::clearance_ends_from_next`]); a shot without an end is aimed at the goal
//!   centre ([`ExtractStats::shot_ends_imputed`]).
//! - Points off the pitch (the ball crossing a line; Metrica records up to about 5 % beyond)
//!   are clamped onto it ([`ExtractStats::clamped_points`]), so every point of every
//!   possession is on the pitch.
//! - Carries of at most [`ExtractParams::min_carry`] metres are dropped
//!   ([`Dropped::short_carries`]): half of StatsBomb's carries are the step between receiving
//!   and passing (median 2.8-3.1 m), which would be a "dribble" into the cell the ball is
//!   already in.
//! - **Implied carries** ([`ImpliedCarries`]): a source that records no carries (Metrica
//!   games 1-2) shows a dribble only as a gap: when the next ball action of the sequence
//!   starts more than `min_carry` metres from where the previous one ended, a `Dribble` from
//!   that end to that start is inserted before it ([`ExtractStats::implied_carries`]). By
//!   default this is done exactly for matches without any carry event.
//!
//! # Measured on the real files (default parameters)
//! `tests/real_data.rs` prints these (two StatsBomb matches, three Metrica games):
//!
//! | | StatsBomb | Metrica |
//! |---|---|---|
//! | possessions (per match) | 220 (99, 121) | 733 (248, 213, 272) |
//! | actions per possession: mean (max) | 8.24 (41) | 4.39 (31) |
//! | pass / cross / dribble / clear / shot | 1231 / 25 / 531 / 1 / 25 | 2370 / 29 / 720 / 47 / 52 |
//! | ends: shot / lost / stoppage / period end | 25 / 173 / 22 / 0 | 52 / 582 / 96 / 3 |
//! | implied carries | 0 | 406 (games 1-2) |
//! | carries of at most 3 m dropped (carries recorded) | 597 (1950) | 762 (1395, game 3) |
//! | set-piece possessions left out (their actions) | 141 (1708) | 242 (1444) |
//! | other team's ball actions ignored | 216 | 0 |
//! | renumbered possessions played on | 29 (27 in `15986.json`) | 0 |
//! | actions lacking coordinates / points clamped | 0 / 0 | 11 / 65 |
//!
//! The thesis had 20,337 training possessions from 92 games (221 a game); Metrica gives 244
//! a game, StatsBomb 110 (its possessions last longer: it counts 198 and 144 possessions in
//! the two matches, 110 and 91 of them open play). StatsBomb records nearly every clearance
//! (48 of 49) as an event of the defending team inside the attacker's possession, so
//! StatsBomb possessions hold almost no `Clear` actions. Loading and extracting one
//! StatsBomb match takes about 8 ms in release (load 7.5 ms, extraction 0.1 ms).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::event::{Event, EventKind, Match};
use crate::pitch::{ActionKind, LENGTH, PitchPoint};
use crate::possession::{BallAction, Possession, PossessionEnd};

/// When to insert implied carries (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum ImpliedCarries {
    /// Only in matches without any [`EventKind::Carry`] (Metrica games 1-2).
    #[default]
    Auto,
    /// In every match (also bridges gaps between recorded carries and passes).
    Always,
    /// Never.
    Never,
}

/// Parameters of [`possessions`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExtractParams {
    /// A dribble moves the ball more than this many metres (default 3): shorter carries are
    /// dropped, and a longer gap between two actions is an implied carry. At least 0.
    pub min_carry: f64,
    /// When to insert implied carries (default [`ImpliedCarries::Auto`]).
    pub implied_carries: ImpliedCarries,
    /// Sequences with fewer actions are dropped (default 1, at least 1).
    pub min_actions: usize,
    /// Sequences with more actions are dropped (default `None`: no limit).
    pub max_actions: Option<usize>,
}

impl Default for ExtractParams {
    fn default() -> Self {
        Self {
            min_carry: 3.0,
            implied_carries: ImpliedCarries::Auto,
            min_actions: 1,
            max_actions: None,
        }
    }
}

impl ExtractParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(Error::InvalidParameter { what });
        if !(self.min_carry.is_finite() && self.min_carry >= 0.0) {
            return bad(format!(
                "min_carry must be finite and >= 0, is {}",
                self.min_carry
            ));
        }
        if self.min_actions == 0 {
            return bad("min_actions must be at least 1".into());
        }
        if let Some(max) = self.max_actions
            && max < self.min_actions
        {
            return bad(format!(
                "max_actions {max} is below min_actions {}",
                self.min_actions
            ));
        }
        Ok(())
    }
}

/// What the extraction left out, and why.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dropped {
    /// Possessions left out because they are not open play (set-piece possessions; counted
    /// once per possession with at least one ball action of its team).
    pub set_piece_possessions: usize,
    /// Ball actions of the team in possession in those possessions.
    pub not_open_play: usize,
    /// Ball actions by the team not in possession (ignored).
    pub other_team: usize,
    /// Ball actions of events without a possession.
    pub no_possession: usize,
    /// Ball actions lacking a start point, or an end point (other than clearances and shots).
    pub missing_coordinates: usize,
    /// Carries of at most `min_carry` metres.
    pub short_carries: usize,
    /// Sequences with fewer than `min_actions` actions.
    pub too_short: usize,
    /// Sequences with more than `max_actions` actions.
    pub too_long: usize,
}

impl Dropped {
    fn merge(&mut self, o: &Self) {
        self.set_piece_possessions += o.set_piece_possessions;
        self.not_open_play += o.not_open_play;
        self.other_team += o.other_team;
        self.no_possession += o.no_possession;
        self.missing_coordinates += o.missing_coordinates;
        self.short_carries += o.short_carries;
        self.too_short += o.too_short;
        self.too_long += o.too_long;
    }
}

/// Counts of one extraction (or, [`merged`](Self::merge), of many): serializable, so an
/// experiment can write them as JSON.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ExtractStats {
    /// Matches extracted.
    pub matches: usize,
    /// Possessions emitted.
    pub possessions: usize,
    /// Actions in them.
    pub actions: usize,
    /// Mean actions per possession (0 without possessions).
    pub mean_actions: f64,
    /// Most actions in one possession.
    pub max_actions: usize,
    /// Actions per type.
    pub action_mix: BTreeMap<ActionKind, usize>,
    /// Possessions per way of ending.
    pub ends: BTreeMap<PossessionEnd, usize>,
    /// Implied carries inserted (in emitted possessions).
    pub implied_carries: usize,
    /// Clearances whose end is the next event's start (in emitted possessions).
    pub clearance_ends_from_next: usize,
    /// Shots without an end point, aimed at the goal centre (in emitted possessions).
    pub shot_ends_imputed: usize,
    /// Points clamped onto the pitch (in emitted possessions).
    pub clamped_points: usize,
    /// Sequences that went on across a change of the provider's possession number with the
    /// same team in possession (module docs).
    pub renumbered_continued: usize,
    /// What was left out.
    pub dropped: Dropped,
}

impl ExtractStats {
    /// Adds `other`'s counts to these (the mean is recomputed, the maximum kept).
    pub fn merge(&mut self, other: &Self) {
        self.matches += other.matches;
        self.possessions += other.possessions;
        self.actions += other.actions;
        self.max_actions = self.max_actions.max(other.max_actions);
        for (&k, &n) in &other.action_mix {
            *self.action_mix.entry(k).or_insert(0) += n;
        }
        for (&k, &n) in &other.ends {
            *self.ends.entry(k).or_insert(0) += n;
        }
        self.implied_carries += other.implied_carries;
        self.clearance_ends_from_next += other.clearance_ends_from_next;
        self.shot_ends_imputed += other.shot_ends_imputed;
        self.clamped_points += other.clamped_points;
        self.renumbered_continued += other.renumbered_continued;
        self.dropped.merge(&other.dropped);
        self.update_mean();
    }

    fn update_mean(&mut self) {
        self.mean_actions = if self.possessions == 0 {
            0.0
        } else {
            self.actions as f64 / self.possessions as f64
        };
    }
}

/// A possession: period, number, team in possession.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Key {
    period: u8,
    number: u32,
    team: u8,
}

/// The sequence being built.
#[derive(Debug)]
struct Sequence {
    key: Key,
    actions: Vec<BallAction>,
    /// Where the previous action ended, `None` after a skipped action (no implied carry
    /// across it).
    last_to: Option<PitchPoint>,
    implied: usize,
    clearance_from_next: usize,
    shot_imputed: usize,
    clamped: usize,
    /// The other team made a ball action or a recovery since this sequence's last action.
    interrupted: bool,
}

/// The point as seen by the other team (each team's frame is the other's rotated by 180
/// degrees).
fn rotated(p: PitchPoint) -> PitchPoint {
    PitchPoint {
        x: LENGTH - p.x,
        y: -p.y,
    }
}

/// What a change of possession number means for the open sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Break {
    /// The sequence ends so.
    End(PossessionEnd),
    /// The same team plays on in open play (a renumbering, module docs).
    SameTeamPlaysOn,
}

/// How an open sequence of `team` fares when its possession number changes at `rest[0]`
/// (module docs).
fn at_break(rest: &[Event], period: u8, team: u8) -> Break {
    for e in rest {
        if e.period != period {
            return Break::End(PossessionEnd::PeriodEnd);
        }
        match e.kind {
            EventKind::SetPiece | EventKind::Foul | EventKind::BallOut => {
                return Break::End(PossessionEnd::Stoppage);
            }
            EventKind::BallLost => return Break::End(PossessionEnd::Lost),
            k if k.is_ball_action() || k == EventKind::Recovery => {
                return if e.team != team {
                    Break::End(PossessionEnd::Lost)
                } else if e.open_play {
                    Break::SameTeamPlaysOn
                } else {
                    Break::End(PossessionEnd::Stoppage)
                };
            }
            _ => {}
        }
    }
    Break::End(PossessionEnd::PeriodEnd)
}

/// The start of the next located event of the period that is not `Other`, in `team`'s frame.
fn next_ball_point(rest: &[Event], period: u8, team: u8) -> Option<PitchPoint> {
    rest.iter()
        .take_while(|e| e.period == period)
        .filter(|e| e.kind != EventKind::Other)
        .find_map(|e| e.start.map(|p| if e.team == team { p } else { rotated(p) }))
}

struct Extractor<'a> {
    m: &'a Match,
    params: &'a ExtractParams,
    implied: bool,
    out: Vec<Possession>,
    stats: ExtractStats,
    seq: Option<Sequence>,
}

impl Extractor<'_> {
    fn close(&mut self, end: PossessionEnd) {
        let Some(seq) = self.seq.take() else { return };
        let n = seq.actions.len();
        if n == 0 {
            return;
        }
        if n < self.params.min_actions {
            self.stats.dropped.too_short += 1;
            return;
        }
        if self.params.max_actions.is_some_and(|max| n > max) {
            self.stats.dropped.too_long += 1;
            return;
        }
        let s = &mut self.stats;
        s.possessions += 1;
        s.actions += n;
        s.max_actions = s.max_actions.max(n);
        for a in &seq.actions {
            *s.action_mix.entry(a.kind).or_insert(0) += 1;
        }
        *s.ends.entry(end).or_insert(0) += 1;
        s.implied_carries += seq.implied;
        s.clearance_ends_from_next += seq.clearance_from_next;
        s.shot_ends_imputed += seq.shot_imputed;
        s.clamped_points += seq.clamped;
        let team = self.m.teams.get(usize::from(seq.key.team)).map_or_else(
            || format!("team {}", seq.key.team),
            std::clone::Clone::clone,
        );
        self.out.push(Possession {
            source: self.m.source,
            match_id: self.m.id.clone(),
            index: self.out.len(),
            team,
            period: seq.key.period,
            start: seq.actions[0].from,
            actions: seq.actions,
            end,
        });
    }

    /// Adds the ball action `events[i]` of the team in possession `key` (open play).
    fn push(&mut self, i: usize, e: &Event, key: Key) {
        let kind = match e.kind {
            EventKind::Pass { cross: true, .. } => ActionKind::Cross,
            EventKind::Pass { .. } => ActionKind::Pass,
            EventKind::Carry => ActionKind::Dribble,
            EventKind::Shot => ActionKind::Shot,
            EventKind::Clearance => ActionKind::Clear,
            _ => return,
        };
        let ends_sequence = match e.kind {
            EventKind::Shot => Some(PossessionEnd::Shot),
            EventKind::Pass {
                complete: false, ..
            } => Some(PossessionEnd::Lost),
            _ => None,
        };
        let rest = &self.m.events[i + 1..];
        let (mut clearance_from_next, mut shot_imputed) = (0, 0);
        let to = match (e.end, kind) {
            (Some(p), _) => Some(p),
            (None, ActionKind::Clear) => {
                clearance_from_next = 1;
                next_ball_point(rest, e.period, e.team)
            }
            (None, ActionKind::Shot) => {
                shot_imputed = 1;
                Some(PitchPoint::GOAL)
            }
            (None, _) => None,
        };
        let (Some(from), Some(to)) = (e.start, to) else {
            self.stats.dropped.missing_coordinates += 1;
            if let Some(seq) = &mut self.seq {
                seq.last_to = None;
            }
            match ends_sequence {
                Some(PossessionEnd::Shot) => self.close(PossessionEnd::Stoppage),
                Some(end) => self.close(end),
                None => {}
            }
            return;
        };
        let (from_c, to_c) = (from.clamped(), to.clamped());
        let clamped =
            usize::from(from.distance(from_c) > 0.0) + usize::from(to.distance(to_c) > 0.0);
        let min_carry = self.params.min_carry;
        if kind == ActionKind::Dribble && from_c.distance(to_c) <= min_carry {
            self.stats.dropped.short_carries += 1;
            return;
        }
        let implied = self.implied;
        let seq = self.seq.get_or_insert_with(|| Sequence {
            key,
            actions: Vec::new(),
            last_to: None,
            implied: 0,
            clearance_from_next: 0,
            shot_imputed: 0,
            clamped: 0,
            interrupted: false,
        });
        if implied
            && let Some(last) = seq.last_to
            && last.distance(from_c) > min_carry
        {
            seq.actions.push(BallAction {
                kind: ActionKind::Dribble,
                from: last,
                to: from_c,
            });
            seq.implied += 1;
        }
        seq.actions.push(BallAction {
            kind,
            from: from_c,
            to: to_c,
        });
        seq.last_to = Some(to_c);
        seq.interrupted = false;
        seq.clearance_from_next += clearance_from_next;
        seq.shot_imputed += shot_imputed;
        seq.clamped += clamped;
        if let Some(end) = ends_sequence {
            self.close(end);
        }
    }
}

/// The single-possession open-play sequences of `m` (rules in the module docs), in match
/// order, and their counts. Linear in the number of events (plus the look-ahead at each
/// possession change, which stops at the first non-`Other` event).
#[must_use]
pub fn possessions(m: &Match, params: &ExtractParams) -> (Vec<Possession>, ExtractStats) {
    let implied = match params.implied_carries {
        ImpliedCarries::Auto => !m.events.iter().any(|e| e.kind == EventKind::Carry),
        ImpliedCarries::Always => true,
        ImpliedCarries::Never => false,
    };
    let mut x = Extractor {
        m,
        params,
        implied,
        out: Vec::new(),
        stats: ExtractStats {
            matches: 1,
            ..ExtractStats::default()
        },
        seq: None,
    };
    let mut counted_set_piece: Option<Key> = None;
    for (i, e) in m.events.iter().enumerate() {
        if x.seq.as_ref().is_some_and(|s| s.key.period != e.period) {
            x.close(PossessionEnd::PeriodEnd);
        }
        let key = e
            .possession
            .zip(e.possession_team)
            .map(|(number, team)| Key {
                period: e.period,
                number,
                team,
            });
        if let (Some(k), Some(seq)) = (key, &mut x.seq)
            && seq.key != k
        {
            match at_break(&m.events[i..], seq.key.period, seq.key.team) {
                Break::SameTeamPlaysOn if k.team == seq.key.team && !seq.interrupted => {
                    seq.key = k;
                    x.stats.renumbered_continued += 1;
                }
                // The other team had the ball in between, or the provider gives it the
                // new possession.
                Break::SameTeamPlaysOn => x.close(PossessionEnd::Lost),
                Break::End(end) => x.close(end),
            }
        }
        // Stoppages close whatever is open, whoever records them.
        if matches!(
            e.kind,
            EventKind::Foul | EventKind::BallOut | EventKind::SetPiece
        ) {
            x.close(PossessionEnd::Stoppage);
            continue;
        }
        let ball = e.kind.is_ball_action();
        let Some(k) = key else {
            x.stats.dropped.no_possession += usize::from(ball);
            continue;
        };
        if e.team != k.team {
            x.stats.dropped.other_team += usize::from(ball);
            if let Some(seq) = &mut x.seq
                && (ball || e.kind == EventKind::Recovery)
            {
                seq.interrupted = true;
            }
            continue;
        }
        if e.kind == EventKind::BallLost {
            x.close(PossessionEnd::Lost);
        } else if ball {
            if e.open_play {
                x.push(i, e, k);
            } else {
                x.stats.dropped.not_open_play += 1;
                if counted_set_piece != Some(k) {
                    counted_set_piece = Some(k);
                    x.stats.dropped.set_piece_possessions += 1;
                }
                // A possession that turns from open play into a restart has stopped.
                x.close(PossessionEnd::Stoppage);
            }
        }
    }
    x.close(PossessionEnd::PeriodEnd);
    x.stats.update_mean();
    (x.out, x.stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Source;

    #[allow(clippy::unnecessary_wraps)] // events take optional points
    fn p(x: f64, y: f64) -> Option<PitchPoint> {
        Some(PitchPoint { x, y })
    }

    fn ev(
        team: u8,
        possession: u32,
        kind: EventKind,
        start: Option<PitchPoint>,
        end: Option<PitchPoint>,
    ) -> Event {
        Event {
            period: 1,
            time: 0.0,
            team,
            kind,
            start,
            end,
            possession: Some(possession),
            possession_team: Some(u8::from(possession % 2 == 0)),
            open_play: true,
        }
    }

    fn pass(complete: bool) -> EventKind {
        EventKind::Pass {
            cross: false,
            complete,
        }
    }

    fn game(events: Vec<Event>) -> Match {
        Match {
            id: "t".into(),
            source: Source::Metrica,
            teams: vec!["A".into(), "B".into()],
            events,
            skipped: BTreeMap::new(),
        }
    }

    #[test]
    fn ends_implied_carries_and_frames() {
        use ActionKind::{Clear, Dribble, Pass, Shot};
        use PossessionEnd::{Lost, PeriodEnd, Shot as ShotEnd, Stoppage};
        let m = game(vec![
            // Possession 1 (team 0): pass, gap of 10 m (implied carry), pass, shot.
            ev(0, 1, pass(true), p(30.0, 0.0), p(40.0, 0.0)),
            ev(1, 1, EventKind::Other, p(60.0, 0.0), None),
            ev(0, 1, pass(true), p(50.0, 0.0), p(80.0, 5.0)),
            ev(0, 1, EventKind::Shot, p(80.0, 5.0), None),
            // Possession 2 (team 1): a clearance without an end; the next located event is
            // team 0's recovery at (70, 10) in team 0's frame, i.e. (35, -10) in team 1's.
            ev(1, 2, EventKind::Clearance, p(10.0, 0.0), None),
            ev(0, 3, EventKind::Recovery, p(70.0, 10.0), None),
            // Possession 3 (team 0): an incomplete pass ends it (Lost).
            ev(0, 3, pass(false), p(70.0, 10.0), p(110.0, 40.0)),
            // Possession 4 (team 1): a pass, then a foul (Stoppage).
            ev(1, 4, pass(true), p(20.0, 0.0), p(30.0, 0.0)),
            ev(0, 4, EventKind::Foul, p(30.0, 0.0), None),
            // Possession 5 (team 0): a pass, then the period ends.
            ev(0, 5, pass(true), p(20.0, 0.0), p(30.0, 0.0)),
        ]);
        let (poss, stats) = possessions(&m, &ExtractParams::default());
        let kinds: Vec<Vec<ActionKind>> = poss
            .iter()
            .map(|p| p.actions.iter().map(|a| a.kind).collect())
            .collect();
        assert_eq!(
            kinds,
            vec![
                vec![Pass, Dribble, Pass, Shot],
                vec![Clear],
                vec![Pass],
                vec![Pass],
                vec![Pass]
            ]
        );
        let ends: Vec<PossessionEnd> = poss.iter().map(|p| p.end).collect();
        assert_eq!(ends, vec![ShotEnd, Lost, Lost, Stoppage, PeriodEnd]);
        // The shot has no end: aimed at the goal centre.
        assert!(poss[0].actions[3].to.distance(PitchPoint::GOAL) < 1e-12);
        // The implied carry bridges (40, 0) -> (50, 0).
        let c = poss[0].actions[1];
        assert!(c.from.distance(PitchPoint { x: 40.0, y: 0.0 }) < 1e-12);
        assert!(c.to.distance(PitchPoint { x: 50.0, y: 0.0 }) < 1e-12);
        // The clearance's end is the recovery, in team 1's frame.
        assert!(
            poss[1].actions[0]
                .to
                .distance(PitchPoint { x: 35.0, y: -10.0 })
                < 1e-12
        );
        // The incomplete pass ended off the pitch: clamped.
        let to = poss[2].actions[0].to;
        assert!(to.on_pitch() && to.distance(PitchPoint { x: 105.0, y: 34.0 }) < 1e-12);
        assert_eq!(stats.possessions, 5);
        assert_eq!(stats.implied_carries, 1);
        assert_eq!(stats.clearance_ends_from_next, 1);
        assert_eq!(stats.shot_ends_imputed, 1);
        assert_eq!(stats.clamped_points, 1);
        assert_eq!(stats.actions, 8);
        assert!((stats.mean_actions - 1.6).abs() < 1e-12);
        assert_eq!(stats.max_actions, 4);
        assert_eq!(stats.action_mix[&Pass], 5);
        // With carries recorded somewhere in the match, Auto inserts none.
        let mut with_carry = m.clone();
        with_carry
            .events
            .push(ev(0, 5, EventKind::Carry, p(30.0, 0.0), p(30.5, 0.0)));
        let (poss, stats) = possessions(&with_carry, &ExtractParams::default());
        assert_eq!(poss[0].actions.len(), 3);
        assert_eq!(stats.dropped.short_carries, 1);
        assert_eq!(stats.implied_carries, 0);
    }

    #[test]
    fn set_piece_possessions_and_filters() {
        let mut events = vec![
            ev(0, 1, pass(true), p(30.0, 0.0), p(40.0, 0.0)),
            ev(0, 1, pass(true), p(40.0, 0.0), p(50.0, 0.0)),
            ev(1, 2, pass(true), p(30.0, 0.0), p(40.0, 0.0)),
            ev(1, 2, pass(true), p(40.0, 0.0), p(50.0, 0.0)),
            ev(0, 3, pass(true), None, p(40.0, 0.0)),
            ev(0, 3, pass(true), p(40.0, 0.0), p(50.0, 0.0)),
        ];
        events[2].open_play = false;
        events[3].open_play = false;
        let (poss, stats) = possessions(&game(events.clone()), &ExtractParams::default());
        assert_eq!(poss.len(), 2);
        assert_eq!(stats.dropped.set_piece_possessions, 1);
        assert_eq!(stats.dropped.not_open_play, 2);
        assert_eq!(stats.dropped.missing_coordinates, 1);
        assert_eq!(poss[0].end, PossessionEnd::Lost);
        let params = ExtractParams {
            min_actions: 2,
            ..ExtractParams::default()
        };
        let (poss, stats) = possessions(&game(events), &params);
        assert_eq!(poss.len(), 1);
        assert_eq!(stats.dropped.too_short, 1);
        assert!(params.validate().is_ok());
        for bad in [
            ExtractParams {
                min_carry: f64::NAN,
                ..ExtractParams::default()
            },
            ExtractParams {
                min_actions: 0,
                ..ExtractParams::default()
            },
            ExtractParams {
                min_actions: 3,
                max_actions: Some(2),
                ..ExtractParams::default()
            },
        ] {
            assert!(bad.validate().is_err());
        }
    }

    #[test]
    fn a_renumbered_possession_of_the_same_team_plays_on() {
        // Possessions 1 and 3 are both team 0's.
        let plain = vec![
            ev(0, 1, pass(true), p(30.0, 0.0), p(40.0, 0.0)),
            ev(1, 1, EventKind::Other, p(60.0, 0.0), None),
            ev(0, 3, pass(true), p(40.0, 0.0), p(50.0, 0.0)),
        ];
        let (poss, stats) = possessions(&game(plain.clone()), &ExtractParams::default());
        assert_eq!(poss.len(), 1);
        assert_eq!(poss[0].actions.len(), 2);
        assert_eq!(stats.renumbered_continued, 1);
        // The other team touched the ball in between: two sequences.
        let mut touched = plain.clone();
        touched[1].kind = EventKind::Recovery;
        let (poss, stats) = possessions(&game(touched), &ExtractParams::default());
        assert_eq!(poss.len(), 2);
        assert_eq!(poss[0].end, PossessionEnd::Lost);
        assert_eq!(stats.renumbered_continued, 0);
        // The new possession is a restart: two sequences (the second one not open play).
        let mut restart = plain;
        restart[2].open_play = false;
        let (poss, _) = possessions(&game(restart), &ExtractParams::default());
        assert_eq!(poss.len(), 1);
        assert_eq!(poss[0].end, PossessionEnd::Stoppage);
    }

    #[test]
    fn stats_merge_and_serialize() {
        let m = game(vec![ev(0, 1, pass(true), p(30.0, 0.0), p(40.0, 0.0))]);
        let (_, mut a) = possessions(&m, &ExtractParams::default());
        let b = a.clone();
        a.merge(&b);
        assert_eq!((a.matches, a.possessions, a.actions), (2, 2, 2));
        assert!((a.mean_actions - 1.0).abs() < 1e-12);
        let json = serde_json::to_string(&a).unwrap();
        let back: ExtractStats = serde_json::from_str(&json).unwrap();
        assert_eq!(back, a);
    }
}
