//! The loader on hand-written real-format snippets (valid and malformed) and on simulator output.
#![allow(
    clippy::float_cmp,
    reason = "short decimals parse exactly; exactness is the point"
)]

mod common;

use std::path::Path;

use domains_cad120::format::labels::{parse_activity_labels, parse_segment_labels};
use domains_cad120::format::objects::parse_object_positions;
use domains_cad120::format::skeleton::{FIELDS_PER_LINE, parse_skeleton};
use domains_cad120::{Activity, Error, Joint, SubActivity, load_dataset, simulate_to_dir};

fn parse_err(e: Error) -> (usize, Option<String>, String) {
    match e {
        Error::Parse {
            line,
            field,
            what,
            path,
        } => {
            assert!(path.ends_with("f.txt"), "{}", path.display());
            (line, field, what)
        }
        other => panic!("expected a parse error, got {other}"),
    }
}

const P: &str = "dir/f.txt";

#[test]
fn skeleton_snippet_parses_with_joint_order_and_tolerances() {
    // Windows line endings and a trailing comma, as in some released files.
    let text = format!(
        "{},\r\n{}\r\nEND\r\n",
        common::skeleton_line(1),
        common::skeleton_line(2)
    );
    let frames = parse_skeleton(&text, Path::new(P)).unwrap();
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[1].frame, 2);
    assert_eq!(frames[0].position(Joint::Head).xyz, [0.5, -20.25, 2500.0]);
    assert_eq!(frames[0].position(Joint::LeftHand).xyz[0], 110.5); // joint 12
    assert_eq!(frames[0].position(Joint::RightFoot).xyz[0], 140.5); // joint 15
    assert_eq!(frames[0].orientations[10].matrix[4], 1.0);
    assert_eq!(FIELDS_PER_LINE, 171);
}

#[test]
fn skeleton_errors_name_file_line_and_field() {
    let good = common::skeleton_line(1);
    // Truncated line (a frame cut mid-way).
    let cut: String = good.split(',').take(100).collect::<Vec<_>>().join(",");
    let (line, _, what) =
        parse_err(parse_skeleton(&format!("{good}\n{cut}\nEND\n"), Path::new(P)).unwrap_err());
    assert_eq!(line, 2);
    assert!(what.contains("171"), "{what}");
    // Non-numeric field: the left hand's y (joint 12).
    let mut f: Vec<&str> = good.split(',').collect();
    let col = 1 + 11 * 14 + 1; // 0-based: joint 12 y
    f[col] = "abc";
    let (line, field, _) =
        parse_err(parse_skeleton(&format!("{}\nEND\n", f.join(",")), Path::new(P)).unwrap_err());
    assert_eq!(line, 1);
    let field = field.unwrap();
    assert!(field.contains("joint 12 left hand: y"), "{field}");
    // NaN is refused, not leaked.
    f[col] = "nan";
    assert!(parse_skeleton(&format!("{}\nEND\n", f.join(",")), Path::new(P)).is_err());
    // Missing END.
    let (line, _, what) =
        parse_err(parse_skeleton(&format!("{good}\n"), Path::new(P)).unwrap_err());
    assert_eq!(line, 2);
    assert!(what.contains("END"));
    // Wrong joint count: 14 full joints of 4 position-only fields short.
    let short: String = good
        .split(',')
        .take(FIELDS_PER_LINE - 4)
        .collect::<Vec<_>>()
        .join(",");
    let (line, _, _) =
        parse_err(parse_skeleton(&format!("{short}\nEND\n"), Path::new(P)).unwrap_err());
    assert_eq!(line, 1);
    let long = format!("{good},1,2,3,1");
    assert!(parse_skeleton(&format!("{long}\nEND\n"), Path::new(P)).is_err());
    // Frames must increase; nothing after END.
    let (line, _, _) = parse_err(
        parse_skeleton(
            &format!(
                "{}\n{}\nEND\n",
                common::skeleton_line(2),
                common::skeleton_line(2)
            ),
            Path::new(P),
        )
        .unwrap_err(),
    );
    assert_eq!(line, 2);
    let (line, _, _) =
        parse_err(parse_skeleton(&format!("{good}\nEND\n{good}\n"), Path::new(P)).unwrap_err());
    assert_eq!(line, 3);
    // A non-integer frame number.
    let bad_frame = good.replacen('1', "x", 1);
    let (_, field, _) =
        parse_err(parse_skeleton(&format!("{bad_frame}\nEND\n"), Path::new(P)).unwrap_err());
    assert!(field.unwrap().contains("frame"));
}

#[test]
fn label_snippets_parse() {
    let a = parse_activity_labels(
        "0510175411,microwaving_food,Subject1,1:microwave,2:bowl,\n\n0510175412,having_meal,Subject1,1:cup\n",
        Path::new(P),
    )
    .unwrap();
    assert_eq!(a.len(), 2);
    assert_eq!(a[0].activity, Activity::MicrowavingFood);
    assert_eq!(a[0].objects[1].kind, "bowl");
    assert_eq!(a[1].objects.len(), 1);
    let s = parse_segment_labels(
        "0510175411,1,46,reaching,reachable,stationary\n0510175411,47,90,scrubbing,cleanable,cleaner\n",
        Path::new(P),
    )
    .unwrap();
    assert_eq!(s[0].sub_activity, SubActivity::Reaching);
    assert_eq!((s[0].start, s[0].end), (1, 46));
    assert_eq!(s[1].sub_activity, SubActivity::Cleaning);
    assert_eq!(s[1].affordances, ["cleanable", "cleaner"]);
}

#[test]
fn bad_label_lines_give_typed_errors() {
    let p = Path::new(P);
    let (line, field, _) = parse_err(
        parse_activity_labels("1,making_cereal,Subject1\n2,baking,Subject1\n", p).unwrap_err(),
    );
    assert_eq!((line, field.as_deref()), (2, Some("2 (activity)")));
    let (line, field, _) =
        parse_err(parse_activity_labels("1,making_cereal,Subject1,bowl\n", p).unwrap_err());
    assert_eq!(line, 1);
    assert!(field.unwrap().contains("object"));
    let (_, field, _) =
        parse_err(parse_activity_labels("1,making_cereal,Subject1,x:bowl\n", p).unwrap_err());
    assert!(field.unwrap().contains("object"));
    assert!(parse_activity_labels("1,making_cereal\n", p).is_err());
    assert!(parse_activity_labels("1,making_cereal,S\n1,making_cereal,S\n", p).is_err());
    let (line, field, _) =
        parse_err(parse_segment_labels("1,1,5,reaching,a\n1,9,x,placing,a\n", p).unwrap_err());
    assert_eq!((line, field.as_deref()), (2, Some("3 (end frame)")));
    let (_, field, _) = parse_err(parse_segment_labels("1,9,5,reaching,a\n", p).unwrap_err());
    assert_eq!(field.as_deref(), Some("3 (end frame)"));
    let (_, field, _) = parse_err(parse_segment_labels("1,1,5,dancing,a\n", p).unwrap_err());
    assert_eq!(field.as_deref(), Some("4 (sub-activity)"));
    assert!(parse_segment_labels("1,1,5\n", p).is_err());
    assert!(parse_segment_labels("1,1,5,reaching,,a\n", p).is_err());
}

#[test]
fn object_position_snippets() {
    let p = Path::new(P);
    let o = parse_object_positions("1,1,10,20,2500\n1,2,0.5,1,2\n2,1,11,20,2500\n", p).unwrap();
    assert_eq!(o.len(), 3);
    assert_eq!(o[1].xyz, [0.5, 1.0, 2.0]);
    assert!(parse_object_positions("1,1,10,20\n", p).is_err());
    let (_, field, _) = parse_err(parse_object_positions("1,1,10,y,2\n", p).unwrap_err());
    assert_eq!(field.as_deref(), Some("4 (y)"));
    let (line, _, _) = parse_err(parse_object_positions("2,1,0,0,0\n1,1,0,0,0\n", p).unwrap_err());
    assert_eq!(line, 2);
}

#[test]
fn folder_layout_errors() {
    let dir = common::temp_dir("layout");
    assert!(matches!(load_dataset(&dir), Err(Error::Layout { .. })));
    let adir = dir.join("Subject1_annotations").join("having_meal");
    std::fs::create_dir_all(&adir).unwrap();
    std::fs::write(
        adir.join("activityLabel.txt"),
        "0001,having_meal,Subject1,1:cup\n",
    )
    .unwrap();
    std::fs::write(adir.join("labeling.txt"), "0001,1,2,reaching,reachable\n").unwrap();
    // Skeleton missing.
    assert!(matches!(load_dataset(&dir), Err(Error::Layout { .. })));
    std::fs::write(
        adir.join("0001.txt"),
        format!(
            "{}\n{}\nEND\n",
            common::skeleton_line(1),
            common::skeleton_line(2)
        ),
    )
    .unwrap();
    let d = load_dataset(&dir).unwrap();
    assert_eq!(d.videos.len(), 1);
    assert!(d.videos[0].objects.is_none());
    // Affordance count disagreeing with the object list.
    std::fs::write(
        adir.join("labeling.txt"),
        "0001,1,2,reaching,reachable,stationary\n",
    )
    .unwrap();
    assert!(matches!(load_dataset(&dir), Err(Error::Layout { .. })));
    // Segment beyond the skeleton.
    std::fs::write(adir.join("labeling.txt"), "0001,1,3,reaching,reachable\n").unwrap();
    assert!(matches!(load_dataset(&dir), Err(Error::Layout { .. })));
    // Malformed skeleton inside a folder: the error names that file.
    std::fs::write(adir.join("labeling.txt"), "0001,1,2,reaching,reachable\n").unwrap();
    std::fs::write(
        adir.join("0001.txt"),
        format!("{}\n", common::skeleton_line(1)),
    )
    .unwrap();
    match load_dataset(&dir).unwrap_err() {
        Error::Parse { path, line, .. } => {
            assert!(path.ends_with("0001.txt"));
            assert_eq!(line, 2);
        }
        e => panic!("{e}"),
    }
}

#[test]
fn loads_simulator_output() {
    let dir = common::temp_dir("sim");
    let sim = simulate_to_dir(&common::small_params(1), 3, &dir).unwrap();
    assert!(
        dir.join("Subject1_annotations/making_cereal/activityLabel.txt")
            .is_file()
    );
    let d = load_dataset(&dir).unwrap();
    assert_eq!(d.videos.len(), 10);
    assert_eq!(d, sim);
    for v in &d.videos {
        let segs = &v.segments;
        assert_eq!(segs[0].start, v.skeleton[0].frame);
        assert_eq!(segs.last().unwrap().end, v.skeleton.last().unwrap().frame);
        for w in segs.windows(2) {
            assert_eq!(w[1].start, w[0].end + 1);
        }
    }
}
