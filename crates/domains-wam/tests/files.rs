//! Scene JSON and trajectory CSV: lossless round trips, malformed input with typed errors,
//! and the demonstration folder layout.

mod common;

use std::path::Path;

use common::{config_in_limits, q, temp_dir};
use domains_wam::{
    BoxShape, Config, Demonstration, Error, JointLimits, Scene, SceneFormat, Task, Trajectory,
    load_demonstrations, load_scene, load_trajectory, write_demonstration, write_scene,
};
use proptest::prelude::*;

fn arb_box() -> impl Strategy<Value = BoxShape> {
    (
        proptest::array::uniform3(-2.0f64..2.0),
        proptest::array::uniform3(1e-6f64..1.0),
        -10.0f64..10.0,
    )
        .prop_map(|(center, half_extents, yaw)| BoxShape {
            center,
            half_extents,
            yaw,
        })
}

fn arb_scene() -> impl Strategy<Value = Scene> {
    (
        "[a-zA-Z0-9 _\\-\"\\\\é]{0,20}",
        prop_oneof![
            Just(Task::ApproachRight),
            Just(Task::ApproachLeft),
            Just(Task::CanMoving)
        ],
        arb_box(),
        arb_box(),
        proptest::collection::vec(arb_box(), 0..8),
        config_in_limits(),
        config_in_limits(),
    )
        .prop_map(|(name, task, table, mut target, obstacles, start, goal)| {
            // Approach targets must be off the base axis.
            target.center[0] = target.center[0].abs() + 0.1;
            Scene {
                format: SceneFormat::V1,
                name,
                task,
                table,
                target,
                obstacles,
                start,
                goal,
            }
        })
}

/// Arbitrary finite floats, including extreme magnitudes and negative zero.
fn arb_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e3f64..1e3,
        Just(-0.0),
        Just(f64::MIN_POSITIVE),
        Just(1e-300),
        (-1.0f64..1.0).prop_map(|x| x * 1e-12),
    ]
}

fn arb_trajectory() -> impl Strategy<Value = Trajectory> {
    (
        -1e6f64..1e6,
        proptest::collection::vec(
            (1e-9f64..10.0, proptest::array::uniform7(arb_float())),
            1..30,
        ),
    )
        .prop_map(|(t0, rows)| {
            let mut t = t0;
            let mut times = Vec::new();
            let mut configs = Vec::new();
            for (dt, qv) in rows {
                times.push(t);
                configs.push(q(qv));
                // Keep times strictly increasing after rounding.
                t = (t + dt).max(t + t.abs() * 1e-12 + 1e-9);
            }
            Trajectory::new(times, configs).expect("valid")
        })
}

fn bits(t: &Trajectory) -> Vec<u64> {
    t.times()
        .iter()
        .copied()
        .chain(
            t.configs()
                .iter()
                .flat_map(|c| c.as_array().iter().copied()),
        )
        .map(f64::to_bits)
        .collect()
}

proptest! {
    #![proptest_config(common::cases(64))]

    #[test]
    fn scene_json_round_trips_exactly(scene in arb_scene()) {
        let text = scene.to_json();
        let back = Scene::from_json(&text, Path::new("mem.json"), &JointLimits::wam()).expect("reload");
        prop_assert_eq!(&back, &scene);
        prop_assert_eq!(back.to_json(), text);
    }

    #[test]
    fn csv_round_trips_bit_for_bit(t in arb_trajectory()) {
        let text = t.to_csv();
        let back = Trajectory::from_csv(&text, Path::new("mem.csv")).expect("reload");
        prop_assert_eq!(bits(&back), bits(&t));
    }

    /// Cutting a CSV file anywhere gives either the samples before the cut (the cut fell at
    /// a line boundary or left a complete row) or a parse error on the cut line; never a
    /// panic or a silently altered sample.
    #[test]
    fn truncated_csv_is_a_prefix_or_an_error_on_the_cut_line(t in arb_trajectory(), cut in 0.0f64..1.0) {
        let text = t.to_csv();
        let at = ((text.len() as f64) * cut) as usize;
        let part = &text[..at];
        let cut_line = part.lines().count().max(1);
        match Trajectory::from_csv(part, Path::new("cut.csv")) {
            Ok(back) => {
                let n = back.len();
                prop_assert!(n <= t.len());
                prop_assert_eq!(&back.times()[..n - 1], &t.times()[..n - 1]);
                prop_assert_eq!(&back.configs()[..n - 1], &t.configs()[..n - 1]);
            }
            Err(Error::Parse { line, path, .. }) => {
                prop_assert_eq!(path.to_str(), Some("cut.csv"));
                prop_assert!(line == cut_line || (line == 1 && cut_line <= 2), "line {} cut {}", line, cut_line);
            }
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }

    /// Replacing one numeric field by junk names that line and field.
    #[test]
    fn non_numeric_fields_are_reported_with_line_and_field(
        t in arb_trajectory(), row in 0usize..30, col in 0usize..8, junk in "[a-z]{1,3}|1\\.2\\.3|inf|NaN|",
    ) {
        let text = t.to_csv();
        let row = row % t.len();
        let lines: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(i, l)| {
                if i == row + 1 {
                    let mut f: Vec<String> = l.split(',').map(str::to_owned).collect();
                    f[col].clone_from(&junk);
                    f.join(",")
                } else {
                    l.to_owned()
                }
            })
            .collect();
        let err = Trajectory::from_csv(&lines.join("\n"), Path::new("bad.csv")).expect_err("junk");
        match err {
            Error::Parse { line, field, .. } => {
                prop_assert_eq!(line, row + 2);
                let expected = if col == 0 { "t".to_owned() } else { format!("q{col}") };
                prop_assert_eq!(field, Some(expected));
            }
            e => prop_assert!(false, "unexpected error {e}"),
        }
    }
}

fn parse_err(text: &str) -> (usize, Option<String>, String) {
    match Trajectory::from_csv(text, Path::new("x.csv")) {
        Err(Error::Parse {
            line, field, what, ..
        }) => (line, field, what),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn malformed_csv_cases() {
    let h = "t,q1,q2,q3,q4,q5,q6,q7\n";
    assert_eq!(parse_err("").0, 1);
    assert_eq!(parse_err("\n\n").0, 1);
    assert_eq!(parse_err("time,a,b\n0,0,0\n").0, 1);
    assert_eq!(parse_err(h).0, 1);
    // Too few fields on line 3.
    let (line, field, _) = parse_err(&format!("{h}0,0,0,0,0,0,0,0\n1,0,0\n"));
    assert_eq!((line, field), (3, None));
    // Non-increasing time on line 3.
    let (line, field, _) = parse_err(&format!("{h}1,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0\n"));
    assert_eq!((line, field.as_deref()), (3, Some("t")));
    // An angle beyond the configuration bound.
    let (line, field, _) = parse_err(&format!("{h}0,0,0,0,0,5e3,0,0\n"));
    assert_eq!((line, field.as_deref()), (2, Some("q5")));
    // Infinity is rejected though it parses as a float.
    let (line, field, what) = parse_err(&format!("{h}0,0,inf,0,0,0,0,0\n"));
    assert_eq!((line, field.as_deref()), (2, Some("q2")));
    assert!(what.contains("non-finite"));
    // Tolerated: spaces, CRLF, blank lines, an upper-case header.
    let ok = Trajectory::from_csv(
        "T, Q1,Q2,Q3,Q4,Q5,Q6,Q7\r\n\r\n0, 1,2,3,0,0,0,0\r\n0.5,0,0,0,0,0,0,-1\r\n\n",
        Path::new("x.csv"),
    )
    .expect("tolerated");
    assert_eq!(ok.len(), 2);
    assert_eq!(ok.configs()[0].get(2).to_bits(), 3f64.to_bits());
}

fn scene_err(text: &str) -> Error {
    Scene::from_json(text, Path::new("s.json"), &JointLimits::wam()).expect_err("invalid")
}

fn sample_scene() -> Scene {
    Scene {
        format: SceneFormat::V1,
        name: "s".into(),
        task: Task::CanMoving,
        table: BoxShape {
            center: [0.75, 0.0, -0.325],
            half_extents: [0.5, 0.75, 0.025],
            yaw: 0.0,
        },
        target: BoxShape {
            center: [0.6, 0.1, -0.24],
            half_extents: [0.033, 0.033, 0.06],
            yaw: 0.2,
        },
        obstacles: vec![BoxShape {
            center: [0.5, -0.3, -0.2],
            half_extents: [0.05, 0.1, 0.1],
            yaw: 1.0,
        }],
        start: Config::ZERO,
        goal: q([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]),
    }
}

#[test]
fn malformed_scene_cases() {
    let good = sample_scene().to_json();
    // Truncated JSON: a syntax error with the line it ran out on.
    let cut = &good[..good.len() / 2];
    match scene_err(cut) {
        Error::Json { line, path, .. } => {
            assert_eq!(path.to_str(), Some("s.json"));
            assert!(line >= cut.lines().count().saturating_sub(1), "line {line}");
        }
        e => panic!("{e}"),
    }
    // Unknown format tag, unknown field, missing field, non-numeric value.
    for bad in [
        good.replace("wam-scene/1", "wam-scene/9"),
        good.replace("\"yaw\": 1.0", "\"yaw\": 1.0, \"roll\": 0.0"),
        good.replace("\"task\": \"can-moving\",", ""),
        good.replace("\"task\": \"can-moving\"", "\"task\": \"juggling\""),
        good.replace("\"yaw\": 1.0", "\"yaw\": \"one\""),
        good.replace("0.7\n", "null\n"),
    ] {
        assert!(matches!(scene_err(&bad), Error::Json { .. }), "{bad}");
    }
    // Values out of range name the field.
    let mut s = sample_scene();
    s.obstacles[0].half_extents[1] = -0.1;
    match scene_err(&s.to_json()) {
        Error::InvalidScene { path, field, .. } => {
            assert_eq!(path.as_deref(), Some(Path::new("s.json")));
            assert_eq!(field, "obstacles[0].half_extents[1]");
        }
        e => panic!("{e}"),
    }
    let mut s = sample_scene();
    s.goal = q([0.0, 0.0, 0.0, -1.5, 0.0, 0.0, 0.0]);
    match scene_err(&s.to_json()) {
        Error::InvalidScene { field, .. } => assert_eq!(field, "goal[3]"),
        e => panic!("{e}"),
    }
    let mut s = sample_scene();
    s.task = Task::ApproachLeft;
    s.target.center = [0.0, 0.01, -0.2];
    match scene_err(&s.to_json()) {
        Error::InvalidScene { field, .. } => assert_eq!(field, "target.center"),
        e => panic!("{e}"),
    }
    // The writer refuses what the reader would reject.
    let dir = temp_dir("badwrite");
    let mut s = sample_scene();
    s.table.yaw = f64::NAN;
    assert!(matches!(
        write_scene(&dir.join("x.json"), &s),
        Err(Error::InvalidScene { .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn files_on_disk_and_demonstration_folders() {
    let dir = temp_dir("demos");
    let limits = JointLimits::wam();
    let scene = sample_scene();
    let traj = Trajectory::straight(&scene.start, &scene.goal, 5, 2.0).expect("traj");
    for name in ["b", "a"] {
        write_demonstration(
            &dir,
            &Demonstration {
                name: name.into(),
                scene: scene.clone(),
                trajectory: traj.clone(),
            },
        )
        .expect("write");
    }
    assert_eq!(
        load_scene(&dir.join("a.json"), &limits).expect("scene"),
        scene
    );
    assert_eq!(load_trajectory(&dir.join("a.csv")).expect("csv"), traj);
    let demos = load_demonstrations(&dir, &limits).expect("load");
    assert_eq!(
        demos.iter().map(|d| d.name.as_str()).collect::<Vec<_>>(),
        ["a", "b"]
    );
    assert_eq!(demos[1].trajectory, traj);
    // A trajectory without its scene is a layout error naming the file.
    std::fs::remove_file(dir.join("b.json")).expect("rm");
    match load_demonstrations(&dir, &limits) {
        Err(Error::Layout { path, .. }) => assert!(path.ends_with("b.csv")),
        other => panic!("{other:?}"),
    }
    // A missing file is an I/O error naming it.
    match load_trajectory(&dir.join("zzz.csv")) {
        Err(Error::Io { path, .. }) => assert!(path.ends_with("zzz.csv")),
        other => panic!("{other:?}"),
    }
    assert!(
        write_demonstration(
            &dir,
            &Demonstration {
                name: "../x".into(),
                scene,
                trajectory: traj,
            }
        )
        .is_err()
    );
    std::fs::remove_dir_all(&dir).ok();
}
