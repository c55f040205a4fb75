//! The loaders and the extraction on the real files: the two StatsBomb matches and the three
//! Metrica sample games of `$IOC_DATASETS` (else `../shared/datasets` next to the project).
//! Each test skips with a note when the data is absent. The tests of this file run one at a
//! time (a lock) so that the timing and the peak-memory figures they print are not those of
//! a neighbour.

mod common;

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use domains_soccer::{
    ActionKind, EventKind, ExtractParams, ExtractStats, Match, Possession, PossessionEnd, load_dir,
    match_files, pitch::LENGTH, possessions, read_statsbomb,
};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn lock() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Checks what every possession must satisfy, whatever the source.
fn check_possession(p: &Possession) {
    let what = format!("{} possession {}", p.match_id, p.index);
    assert!(!p.actions.is_empty(), "{what}: no actions");
    assert!(
        p.start.distance(p.actions[0].from) < 1e-12,
        "{what}: start is not the first action's origin"
    );
    assert!(p.start.on_pitch(), "{what}: start off the pitch");
    for (i, a) in p.actions.iter().enumerate() {
        assert!(
            a.from.on_pitch() && a.to.on_pitch(),
            "{what} action {i}: {a:?} off the pitch"
        );
        if a.kind == ActionKind::Shot {
            assert_eq!(
                i + 1,
                p.actions.len(),
                "{what}: a shot before the last action"
            );
        }
    }
    let last_is_shot = p.actions.last().is_some_and(|a| a.kind == ActionKind::Shot);
    assert_eq!(
        last_is_shot,
        p.end == PossessionEnd::Shot,
        "{what}: end {:?}",
        p.end
    );
}

/// Mean normalised start and end `x` of the match's shots, and the share of shots taken in
/// the attacking half.
fn shot_summary(m: &Match) -> (f64, f64, f64, usize) {
    let shots: Vec<_> = m
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Shot)
        .collect();
    let starts: Vec<f64> = shots.iter().filter_map(|e| e.start.map(|p| p.x)).collect();
    let ends: Vec<f64> = shots.iter().filter_map(|e| e.end.map(|p| p.x)).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let attacking = starts.iter().filter(|&&x| x > LENGTH / 2.0).count() as f64;
    (
        mean(&starts),
        mean(&ends),
        attacking / starts.len().max(1) as f64,
        shots.len(),
    )
}

fn print_stats(source: &str, stats: &ExtractStats) {
    println!(
        "{source}: {} matches, {} possessions ({:.1} per match), {:.2} actions per possession \
         (max {}), mix {:?}, ends {:?}, implied carries {}, clamped points {}, dropped {:?}",
        stats.matches,
        stats.possessions,
        stats.possessions as f64 / stats.matches.max(1) as f64,
        stats.mean_actions,
        stats.max_actions,
        stats.action_mix,
        stats.ends,
        stats.implied_carries,
        stats.clamped_points,
        stats.dropped
    );
    println!(
        "{source} stats JSON: {}",
        serde_json::to_string(stats).expect("stats serialize")
    );
}

#[test]
fn statsbomb_matches_load_and_give_sane_possessions() {
    let _guard = lock();
    let Some(dir) = common::dataset("statsbomb") else {
        return;
    };
    let params = ExtractParams::default();
    let mut total = ExtractStats::default();
    let mut n = 0;
    for m in load_dir(&dir).expect("the StatsBomb folder lists") {
        let m = m.expect("every StatsBomb match loads");
        n += 1;
        assert_eq!(m.teams.len(), 2, "{}: teams {:?}", m.id, m.teams);
        assert!(
            m.skipped.is_empty(),
            "{}: unknown types {:?}",
            m.id,
            m.skipped
        );
        assert!(m.events.len() > 3000, "{}: {} events", m.id, m.events.len());
        assert!(m.events.iter().all(|e| e.possession.is_some()));
        let periods: Vec<u8> = m.events.iter().map(|e| e.period).collect();
        assert!(
            periods.windows(2).all(|w| w[0] <= w[1]),
            "{}: periods out of order",
            m.id
        );
        // StatsBomb gives every event in its team's attacking direction: shots are taken
        // near the opponent's goal and land near x = 105.
        let (start_x, end_x, attacking, shots) = shot_summary(&m);
        println!(
            "{}: {} events, teams {:?}, {shots} shots: mean start x {start_x:.1} m, mean end x \
             {end_x:.1} m, {:.0} % in the attacking half",
            m.id,
            m.events.len(),
            m.teams,
            attacking * 100.0
        );
        assert!(start_x > 85.0 && end_x > 95.0 && attacking > 0.95);
        let (poss, stats) = possessions(&m, &params);
        poss.iter().for_each(check_possession);
        assert_eq!(poss.len(), stats.possessions);
        assert!(
            (40..=250).contains(&poss.len()),
            "{}: {} possessions",
            m.id,
            poss.len()
        );
        assert!((1.5..=20.0).contains(&stats.mean_actions));
        for kind in [
            ActionKind::Pass,
            ActionKind::Cross,
            ActionKind::Dribble,
            ActionKind::Shot,
        ] {
            assert!(
                stats.action_mix.get(&kind).copied().unwrap_or(0) > 0,
                "{}: no {kind:?}",
                m.id
            );
        }
        print_stats(&m.id, &stats);
        total.merge(&stats);
    }
    assert_eq!(n, 2);
    print_stats("statsbomb", &total);
}

#[test]
fn metrica_games_load_and_both_halves_attack_positive_x() {
    let _guard = lock();
    let Some(dir) = common::dataset("metrica") else {
        return;
    };
    let files = match_files(&dir).expect("the Metrica folder lists");
    assert_eq!(
        files.iter().map(|f| f.id.as_str()).collect::<Vec<_>>(),
        ["Sample_Game_1", "Sample_Game_2", "Sample_Game_3"]
    );
    let params = ExtractParams::default();
    let mut total = ExtractStats::default();
    for m in load_dir(&dir).expect("the Metrica folder lists") {
        let m = m.expect("every Metrica game loads");
        assert_eq!(m.teams.len(), 2, "{}: teams {:?}", m.id, m.teams);
        assert!(
            m.skipped.is_empty(),
            "{}: unknown types {:?}",
            m.id,
            m.skipped
        );
        // Every team attacks +x in the normalised frame in both halves: its shots are in
        // the attacking half on average, and so are its passes' ends relative to starts.
        let mut per: BTreeMap<(u8, u8), (f64, usize)> = BTreeMap::new();
        for e in m.events.iter().filter(|e| e.kind == EventKind::Shot) {
            if let Some(p) = e.start {
                let s = per.entry((e.period, e.team)).or_default();
                s.0 += p.x;
                s.1 += 1;
            }
        }
        assert_eq!(per.len(), 4, "{}: shots of both teams in both halves", m.id);
        for (&(period, team), &(sum, count)) in &per {
            let mean = sum / count as f64;
            println!(
                "{} period {period} {}: {count} shots, mean x {mean:.1} m",
                m.id,
                m.teams[usize::from(team)]
            );
            assert!(
                mean > 70.0,
                "{} period {period} team {team}: mean shot x {mean}",
                m.id
            );
        }
        let (start_x, _, attacking, shots) = shot_summary(&m);
        let mut derived: BTreeMap<u32, bool> = BTreeMap::new();
        for e in &m.events {
            if let Some(n) = e.possession {
                derived.insert(n, e.open_play);
            }
        }
        let set_piece = derived.values().filter(|&&open| !open).count();
        println!(
            "{}: {} events, {} derived possessions ({set_piece} opened by a set piece), {shots} \
             shots, mean start x {start_x:.1} m, {:.0} % in the attacking half",
            m.id,
            m.events.len(),
            derived.len(),
            attacking * 100.0
        );
        assert!(attacking > 0.95);
        let (poss, stats) = possessions(&m, &params);
        poss.iter().for_each(check_possession);
        assert!(
            (100..=400).contains(&poss.len()),
            "{}: {} possessions",
            m.id,
            poss.len()
        );
        assert!((1.5..=20.0).contains(&stats.mean_actions));
        for kind in [ActionKind::Pass, ActionKind::Dribble, ActionKind::Shot] {
            assert!(
                stats.action_mix.get(&kind).copied().unwrap_or(0) > 0,
                "{}: no {kind:?}",
                m.id
            );
        }
        let has_carries = m.events.iter().any(|e| e.kind == EventKind::Carry);
        assert_eq!(stats.implied_carries > 0, !has_carries, "{}", m.id);
        print_stats(&m.id, &stats);
        total.merge(&stats);
    }
    assert_eq!(total.matches, 3);
    print_stats("metrica", &total);
}

#[test]
fn one_statsbomb_match_loads_and_extracts_quickly() {
    let _guard = lock();
    let Some(dir) = common::dataset("statsbomb") else {
        return;
    };
    let path = dir.join("events").join("15986.json");
    let params = ExtractParams::default();
    let mut load = Vec::new();
    let mut extract = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        let m = read_statsbomb(&path).expect("loads");
        load.push(t.elapsed());
        let t = Instant::now();
        let (poss, _) = possessions(&m, &params);
        extract.push(t.elapsed());
        assert!(!poss.is_empty());
    }
    let ms = |d: &Duration| d.as_secs_f64() * 1e3;
    let min = |v: &[Duration]| v.iter().map(ms).fold(f64::INFINITY, f64::min);
    let mean = |v: &[Duration]| v.iter().map(ms).sum::<f64>() / v.len() as f64;
    // Reported, not asserted (the target is < 100 ms in release on the project's machine).
    println!(
        "15986.json: load {:.1} ms (mean {:.1}), extract {:.2} ms (mean {:.2}), over 5 runs",
        min(&load),
        mean(&load),
        min(&extract),
        mean(&extract)
    );
}

/// Peak resident memory of this process (`VmHWM`, kB), if the system reports it.
fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

#[test]
fn a_folder_of_many_matches_streams_one_match_at_a_time() {
    const COPIES: usize = 40;
    let _guard = lock();
    let Some(dir) = common::dataset("statsbomb") else {
        return;
    };
    let tmp = common::TempDir::new("stream");
    let events = tmp.path().join("events");
    std::fs::create_dir_all(&events).expect("creates");
    let originals = ["15986.json", "barcelona_alaves.json"];
    for i in 0..COPIES {
        let from = dir.join("events").join(originals[i % 2]);
        std::fs::copy(&from, events.join(format!("{}.json", 900_000 + i))).expect("copies");
    }
    std::fs::write(events.join("README.md"), "not an event file").expect("writes");
    let before = peak_rss_kb();
    let mut stream = load_dir(tmp.path()).expect("lists");
    assert_eq!(stream.len(), COPIES);
    // The stream reads lazily: a file broken after listing fails at its own turn only.
    let broken = events.join(format!("{}.json", 900_000 + COPIES - 1));
    std::fs::write(&broken, b"[{\"type\": ").expect("writes");
    let mut ids = Vec::new();
    let mut possessions_total = 0;
    let mut largest = 0;
    let params = ExtractParams::default();
    for (i, m) in stream.by_ref().enumerate() {
        if i + 1 == COPIES {
            let err = m.expect_err("the broken copy fails");
            assert!(err.to_string().contains("900039.json"), "{err}");
            break;
        }
        // Each match is dropped at the end of this iteration, before the next is read.
        let m = m.expect("every copy loads");
        largest = largest.max(m.events.len() * std::mem::size_of::<domains_soccer::Event>());
        possessions_total += possessions(&m, &params).0.len();
        ids.push(m.id);
    }
    assert!(stream.next().is_none());
    let expected: Vec<String> = (0..COPIES - 1).map(|i| (900_000 + i).to_string()).collect();
    assert_eq!(ids, expected, "sorted by file name");
    let after = peak_rss_kb();
    println!(
        "streamed {} matches ({possessions_total} possessions); one match's events take {:.2} MB; \
         peak RSS (VmHWM) before {before:?} kB, after {after:?} kB",
        COPIES - 1,
        largest as f64 / 1e6
    );
    if let (Some(b), Some(a)) = (before, after) {
        // A generous sanity bound only: holding all 39 matches' raw JSON (3.4 MB each) would
        // add about 130 MB, their events far less; streaming adds about one file's worth.
        assert!(
            a.saturating_sub(b) < 256 * 1024,
            "peak RSS grew by {} kB",
            a - b
        );
    }
}

/// Every possession of every real match is a valid start-to-goal path of the decision process
/// on the thesis's grid, with finite, non-negative feature counts (issue 5's test list).
#[test]
fn every_real_possession_is_a_valid_path() {
    let _guard = lock();
    let model = domains_soccer::SoccerProcess::new(domains_soccer::Grid::THESIS, 0).unwrap();
    let params = ExtractParams::default();
    let mut count = 0;
    for source in ["statsbomb", "metrica"] {
        let Some(dir) = common::dataset(source) else {
            return;
        };
        for m in load_dir(&dir).unwrap() {
            let m = m.unwrap();
            for p in possessions(&m, &params).0 {
                let (process, demo) = model.for_possession(&p).unwrap();
                assert_eq!(
                    demo.states.len(),
                    p.actions.len() + 1 + usize::from(p.end != PossessionEnd::Shot)
                );
                let example = ioc_core::Example::new(process, demo)
                    .unwrap_or_else(|e| panic!("{} possession {}: {e}", p.match_id, p.index));
                assert!(
                    example
                        .feature_counts()
                        .iter()
                        .all(|f| f.is_finite() && *f >= 0.0)
                );
                count += 1;
            }
        }
    }
    println!("{count} possessions, every one a valid path");
    assert!(count > 900);
}
