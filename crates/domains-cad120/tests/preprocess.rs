//! Preprocessing invariants on simulated data.

mod common;

use domains_cad120::{
    EndpointFrame, Hand, Intention, NUM_INTENTIONS, PreprocessParams, SubActivity, TargetModel,
    figure_tracks, pipeline, preprocess, simulate,
};

fn data() -> domains_cad120::Dataset {
    simulate(&common::small_params(4), 21)
}

#[test]
fn nine_intentions_no_moving_or_null() {
    let d = data();
    let pre = preprocess(&d, &PreprocessParams::default().validate().unwrap()).unwrap();
    let counts = pre.counts();
    assert!(
        counts.iter().all(|&c| c > 0),
        "every intention occurs: {counts:?}"
    );
    assert!(pre.skipped.null > 0);
    for s in &pre.segments {
        let last = *s.merged.last().unwrap();
        assert!(!matches!(last, SubActivity::Moving | SubActivity::Null));
        assert!(
            s.merged[..s.merged.len() - 1]
                .iter()
                .all(|&m| m == SubActivity::Moving)
        );
        assert_eq!(s.object_in_hand, s.intention.requires_object_in_hand());
        if s.intention == Intention::OpeningMicrowave {
            assert!(
                d.videos[s.video]
                    .label
                    .objects
                    .iter()
                    .any(|o| o.kind == "microwave")
            );
        }
    }
    // Opening is split both ways in simulated data.
    assert!(
        counts[Intention::OpeningMicrowave.index()] > 0
            && counts[Intention::OpeningJar.index()] > 0
    );
}

#[test]
fn segment_boundaries_match_the_labels() {
    let d = data();
    let pre = preprocess(&d, &PreprocessParams::default().validate().unwrap()).unwrap();
    for (vi, v) in d.videos.iter().enumerate() {
        let segs: Vec<_> = pre.segments.iter().filter(|s| s.video == vi).collect();
        for (k, s) in segs.iter().enumerate() {
            assert_eq!(s.order, k);
            assert!(s.start_frame <= s.end_frame);
            assert_eq!(s.positions.len() as u32, s.end_frame - s.start_frame + 1);
            // Starts where a label starts, ends where a label ends; no overlap between segments.
            assert!(v.segments.iter().any(|l| l.start == s.start_frame));
            let last = v.segments.iter().find(|l| l.end == s.end_frame).unwrap();
            assert_eq!(last.sub_activity, *s.merged.last().unwrap());
            if k > 0 {
                assert!(segs[k - 1].end_frame < s.start_frame);
            }
        }
    }
}

#[test]
fn states_are_finite_and_follow_the_hand_dynamics() {
    let d = data();
    let params = PreprocessParams {
        frame_step: 2,
        ..PreprocessParams::default()
    }
    .validate()
    .unwrap();
    let pre = preprocess(&d, &params).unwrap();
    assert!((pre.dt - 2.0 / 30.0).abs() < 1e-12);
    let dynm = ilqr_intent::hand::dynamics(pre.dt, 0.0).unwrap();
    for s in &pre.segments {
        assert!(s.states.iter().all(|v| v.is_finite()));
        assert_eq!(s.states.nrows(), 10);
        assert_eq!(s.actions.ncols() + 1, s.states.ncols());
        for t in 0..s.actions.ncols() {
            let next = dynm.a() * s.states.column(t) + dynm.b() * s.actions.column(t);
            assert!((next - s.states.column(t + 1)).amax() < 1e-9);
            // Velocity = finite difference of positions.
            for k in 0..3 {
                let v = (s.positions[t + 1][k] - s.positions[t][k]) / pre.dt;
                assert!((s.states[(3 + k, t + 1)] - v).abs() < 1e-9);
            }
        }
        assert!(
            s.states
                .row(9)
                .iter()
                .all(|&c| (c - 1.0).abs() < f64::EPSILON)
        );
        // Plausible hand speeds (m/s) after smoothing.
        assert!(s.actions.amax() < 5.0, "{}", s.actions.amax());
    }
}

#[test]
fn dropouts_are_filled_and_counted() {
    let p = domains_cad120::SimulatorParams {
        subjects: 1,
        repetitions: 1,
        dropout_rate: 0.05,
        ..Default::default()
    }
    .validate()
    .unwrap();
    let d = simulate(&p, 2);
    let pre = preprocess(&d, &PreprocessParams::default().validate().unwrap()).unwrap();
    assert!(pre.segments.iter().map(|s| s.dropout_frames).sum::<usize>() > 0);
    assert!(
        pre.segments
            .iter()
            .all(|s| s.states.iter().all(|v| v.is_finite()))
    );
}

#[test]
fn invalid_preprocess_params_are_rejected() {
    let ok = PreprocessParams::default();
    assert!(
        PreprocessParams {
            smoothing_window: 4,
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        PreprocessParams {
            frame_step: 0,
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        PreprocessParams {
            frame_rate: 0.0,
            ..ok.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        PreprocessParams {
            min_positions: 1,
            ..ok
        }
        .validate()
        .is_err()
    );
}

#[test]
fn pipeline_gives_demonstrations_and_targets_near_endpoints() {
    let d = data();
    let (pre, demos) = pipeline(&d, &PreprocessParams::default().validate().unwrap()).unwrap();
    assert_eq!(demos.len(), NUM_INTENTIONS);
    assert_eq!(
        demos.iter().map(Vec::len).sum::<usize>(),
        pre.segments.len()
    );
    for (i, ds) in demos.iter().enumerate() {
        assert!(!ds.is_empty(), "{:?}", Intention::from_index(i));
        let avg = ilqr_intent::average_step_distance(ds, &[0, 1, 2]).unwrap();
        assert!(avg.is_finite() && avg > 0.0);
    }
    let model = TargetModel::fit(&pre.segments, 1e-4).unwrap();
    // Eating and drinking end at the mouth: tight offsets from the head.
    for s in pre.segments.iter().filter(|s| s.anchor.is_some()).take(40) {
        let targets = model.sample_seeded(s.intention, s.anchor, 200, 9).unwrap();
        let mean: Vec<f64> = (0..3)
            .map(|k| targets.iter().map(|t| t[k]).sum::<f64>() / 200.0)
            .collect();
        let e = s.endpoint();
        let dist = (0..3).map(|k| (mean[k] - e[k]).powi(2)).sum::<f64>().sqrt();
        // Door handles end on either side of the microwave, so its offsets are wide.
        let tol = match s.intention {
            Intention::Eating | Intention::Drinking => 0.1,
            _ => 0.5,
        };
        assert!(
            dist < tol,
            "{:?}: sampled mean {dist} m from the endpoint",
            s.intention
        );
    }
    assert_eq!(
        model
            .sample_seeded(Intention::Placing, None, 3, 1)
            .unwrap()
            .len(),
        3
    );
    assert_eq!(
        model
            .sample_seeded(Intention::Reaching, Some([0.0; 3]), 5, 4)
            .unwrap(),
        model
            .sample_seeded(Intention::Reaching, Some([0.0; 3]), 5, 4)
            .unwrap()
    );
}

#[test]
fn draws_placed_at_an_anchor_equal_seeded_samples_bit_for_bit() {
    let d = data();
    let (pre, _) = pipeline(&d, &PreprocessParams::default().validate().unwrap()).unwrap();
    let model = TargetModel::fit(&pre.segments, 1e-4).unwrap();
    let mut checked = 0;
    for (k, intention) in Intention::ALL.into_iter().enumerate() {
        let Some((frame, _)) = model.get(intention) else {
            continue;
        };
        let seed = 31 + k as u64;
        let draws = model.draws_seeded(intention, 6, seed).unwrap();
        assert_eq!(draws.len(), 6);
        // Two anchors: the draws are reused, the placed targets follow the anchor.
        for anchor in [[0.3, -0.2, 1.1], [-1.7, 0.05, 2.4]] {
            let sampled = model
                .sample_seeded(intention, Some(anchor), 6, seed)
                .unwrap();
            let base = model.base(intention, Some(anchor)).unwrap();
            if *frame == EndpointFrame::Absolute {
                assert_eq!(base.map(f64::to_bits), [0u64; 3]);
            }
            for (s, dr) in sampled.iter().zip(&draws) {
                let placed = TargetModel::place(base, *dr);
                assert_eq!(
                    s.map(f64::to_bits),
                    placed.map(f64::to_bits),
                    "{intention:?} at {anchor:?}"
                );
            }
            checked += 1;
        }
        if *frame == EndpointFrame::Offset {
            assert!(model.base(intention, None).is_err());
        }
    }
    assert!(checked >= 4, "{checked}");
}

#[test]
fn active_hand_is_the_moving_one() {
    let d = data();
    let pre = preprocess(&d, &PreprocessParams::default().validate().unwrap()).unwrap();
    let hands = pre.segments.iter().filter(|s| s.hand == Hand::Left).count();
    assert!(hands > 0 && hands < pre.segments.len());
    assert_eq!(figure_tracks(&d, 3).len(), 3);
}
