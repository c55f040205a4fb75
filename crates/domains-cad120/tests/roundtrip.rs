//! Simulator output re-loads losslessly; parsers accept what the writers print for generated
//! input.

mod common;

use std::path::Path;

use domains_cad120::format::objects::{
    ObjectPosition, format_object_positions, parse_object_positions,
};
use domains_cad120::format::skeleton::{
    Orientation, Position, SkeletonFrame, format_skeleton, parse_skeleton,
};
use domains_cad120::{Activity, SimulatorParams, load_dataset, simulate, simulate_to_dir};
use proptest::prelude::*;

#[test]
fn simulation_is_deterministic_and_seed_dependent() {
    let p = common::small_params(1);
    assert_eq!(simulate(&p, 5), simulate(&p, 5));
    assert_ne!(simulate(&p, 5), simulate(&p, 6));
}

#[test]
fn four_subjects_all_activities_round_trip() {
    let dir = common::temp_dir("four");
    let sim = simulate_to_dir(&common::small_params(4), 11, &dir).unwrap();
    assert_eq!(sim.videos.len(), 40);
    let subjects: std::collections::BTreeSet<_> =
        sim.videos.iter().map(|v| v.label.subject.clone()).collect();
    assert_eq!(subjects.len(), 4);
    assert_eq!(load_dataset(&dir).unwrap(), sim);
}

#[test]
fn invalid_simulator_params_are_rejected() {
    let ok = SimulatorParams::default();
    assert!(
        SimulatorParams {
            subjects: 0,
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        SimulatorParams {
            frame_rate: f64::NAN,
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        SimulatorParams {
            sensor_noise_mm: -1.0,
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        SimulatorParams {
            dropout_rate: 0.5,
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        SimulatorParams {
            activities: vec![],
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        SimulatorParams {
            activities: vec![Activity::HavingMeal, Activity::HavingMeal],
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(ok.validate().is_ok());
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e4..1e4f64,
        Just(0.0),
        Just(-0.0),
        Just(1e-300),
        Just(-123_456_789.125)
    ]
}

fn frame_strategy() -> impl Strategy<Value = Vec<SkeletonFrame>> {
    prop::collection::vec(
        (
            prop::collection::vec(finite(), 11 * 10),
            prop::collection::vec(finite(), 15 * 4),
            1u32..5,
        ),
        0..4,
    )
    .prop_map(|rows| {
        let mut frame = 0;
        rows.into_iter()
            .map(|(o, p, gap)| {
                frame += gap;
                SkeletonFrame {
                    frame,
                    orientations: std::array::from_fn(|j| Orientation {
                        matrix: std::array::from_fn(|k| o[j * 10 + k]),
                        confidence: o[j * 10 + 9],
                    }),
                    positions: std::array::from_fn(|j| Position {
                        xyz: std::array::from_fn(|k| p[j * 4 + k]),
                        confidence: p[j * 4 + 3],
                    }),
                }
            })
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn skeleton_writer_and_parser_agree(frames in frame_strategy()) {
        let p = Path::new("gen.txt");
        let text = format_skeleton(&frames, p).unwrap();
        prop_assert_eq!(parse_skeleton(&text, p).unwrap(), frames);
    }

    #[test]
    fn object_writer_and_parser_agree(rows in prop::collection::vec((0u32..3, 1u32..4, finite(), finite(), finite()), 0..20)) {
        let mut frame = 0;
        let pos: Vec<ObjectPosition> = rows
            .into_iter()
            .map(|(gap, _, x, y, z)| {
                frame += gap + 1;
                ObjectPosition { frame, object: 1, xyz: [x, y, z] }
            })
            .collect();
        let p = Path::new("gen_objpos.txt");
        let text = format_object_positions(&pos, p).unwrap();
        prop_assert_eq!(parse_object_positions(&text, p).unwrap(), pos);
    }

    #[test]
    fn parsers_never_panic_on_garbage(text in "[0-9a-zEND,.\\-\n:]{0,400}") {
        let p = Path::new("garbage.txt");
        let _ = parse_skeleton(&text, p);
        let _ = parse_object_positions(&text, p);
        let _ = domains_cad120::format::labels::parse_activity_labels(&text, p);
        let _ = domains_cad120::format::labels::parse_segment_labels(&text, p);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    #[test]
    fn simulated_datasets_round_trip(
        seed in any::<u64>(),
        act in 0usize..10,
        noise in 0.0..10.0f64,
        dropout in 0.0..0.05f64,
        fps in 10.0..40.0f64,
    ) {
        let params = SimulatorParams {
            subjects: 1,
            repetitions: 1,
            activities: vec![Activity::ALL[act], Activity::ALL[(act + 3) % 10]],
            frame_rate: fps,
            sensor_noise_mm: noise,
            dropout_rate: dropout,
            ..SimulatorParams::default()
        }
        .validate()
        .unwrap();
        let dir = common::temp_dir("prop");
        let sim = simulate_to_dir(&params, seed, &dir).unwrap();
        prop_assert_eq!(load_dataset(&dir).unwrap(), sim);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
