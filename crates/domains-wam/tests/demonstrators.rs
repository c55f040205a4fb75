//! Simulated demonstrators: a small set (2 users x 2 demonstrations per task) is
//! collision-free by the crate's own checker, completes its task against the fixed a-priori
//! thresholds, is smooth, deterministic and saved losslessly; the data set files give typed
//! errors. The thesis-sized set (3 x 64) is an `#[ignore]`d release check.

mod common;

use std::sync::OnceLock;

use common::temp_dir;
use domains_wam::demonstrator::{
    Dataset, DatasetParams, DemoParams, DemoRecord, Demonstrator, MANIFEST_FILE, default_users,
    demo_name, demo_seed, ee_path, generate_dataset, load_dataset, write_dataset,
};
use domains_wam::{
    Arm, Config, Demonstration, Error, Reference, SceneParams, Task, TaskEvaluator, TaskParams,
    TaskScore, Trajectory, generate_scene,
};

/// Bounds the demonstrators promise (`DemoParams::default`).
const MAX_VELOCITY: f64 = 1.5;
const MAX_ACCELERATION: f64 = 6.0;

fn small_params(seed: u64) -> DatasetParams {
    DatasetParams {
        seed,
        users: default_users().into_iter().take(2).collect(),
        demos_per_user: 2,
        ..DatasetParams::default()
    }
}

/// The small set, generated once for all tests of this file.
fn small_set() -> &'static Dataset {
    static SET: OnceLock<Dataset> = OnceLock::new();
    SET.get_or_init(|| {
        let params = small_params(7).validate().expect("params");
        generate_dataset(&Arm::wam(), &params).expect("small set")
    })
}

/// Largest |velocity| and |acceleration| by finite differences, at rest before and after.
fn derivatives(traj: &Trajectory, dt: f64) -> (f64, f64) {
    let q: Vec<&[f64; 7]> = traj.configs().iter().map(Config::as_array).collect();
    // Padded with the end samples: at rest before the start and after the goal.
    let mut padded = vec![q[0]];
    padded.extend(&q);
    padded.push(q[q.len() - 1]);
    let (mut v, mut a) = (0.0f64, 0.0f64);
    for w in padded.windows(3) {
        for ((prev, cur), next) in w[0].iter().zip(w[1]).zip(w[2]) {
            v = v.max(((next - cur) / dt).abs());
            a = a.max(((next - 2.0 * cur + prev) / (dt * dt)).abs());
        }
    }
    (v, a)
}

/// Every demonstration checks out against the crate's own evaluator and the bounds.
fn check_record(arm: &Arm, r: &DemoRecord, dt: f64) {
    let d = &r.demonstration;
    let name = &d.name;
    assert_eq!(d.scene.task, r.task, "{name}");
    assert_eq!(*name, demo_name(r.task, r.user, r.index));
    let traj = &d.trajectory;
    assert!(
        (50..=150).contains(&traj.len()),
        "{name}: {} samples",
        traj.len()
    );
    for (k, t) in traj.times().iter().enumerate() {
        assert!((t - k as f64 * dt).abs() < 1e-12, "{name}: fixed rate");
    }
    assert_eq!(
        traj.configs()[0],
        d.scene.start,
        "{name}: starts at the start"
    );
    assert_eq!(
        traj.configs()[traj.len() - 1],
        d.scene.goal,
        "{name}: ends at the goal"
    );
    assert!(
        traj.limit_violation(arm.limits()).is_none(),
        "{name}: within the limits"
    );
    let eval = TaskEvaluator::new(
        arm.clone(),
        &d.scene,
        &TaskParams::default().validate().expect("params"),
    )
    .expect("evaluator");
    let e = eval.evaluate(traj, Reference::Fixed);
    assert!(
        e.collision.collision_free,
        "{name}: collides at {:?}",
        e.collision.first_collision
    );
    assert!(e.completes_task, "{name}: score {:?}", e.score);
    match e.score {
        TaskScore::SideShare(s) => assert!(s >= 0.8, "{name}: side share {s}"),
        TaskScore::Tilt { roll, pitch } => {
            assert!(roll.max(pitch) <= 0.2, "{name}: tilt {roll} {pitch}");
        }
    }
    let (v, a) = derivatives(traj, dt);
    assert!(
        v <= MAX_VELOCITY && a <= MAX_ACCELERATION,
        "{name}: {v} rad/s, {a} rad/s^2"
    );
    assert!(r.attempts >= 1);
}

#[test]
fn small_set_is_collision_free_completes_its_tasks_and_is_smooth() {
    let arm = Arm::wam();
    let set = small_set();
    assert_eq!(set.records.len(), 3 * 2 * 2);
    assert_eq!(set.users.len(), 2);
    for task in Task::ALL {
        let records: Vec<_> = set.task(task).collect();
        assert_eq!(records.len(), 4);
        // Ordered by user, then index.
        let order: Vec<(usize, usize)> = records.iter().map(|r| (r.user, r.index)).collect();
        assert_eq!(order, vec![(0, 0), (0, 1), (1, 0), (1, 1)]);
        for r in records {
            check_record(&arm, r, set.dt);
        }
    }
    // Each demonstration has its own scene.
    for (i, a) in set.records.iter().enumerate() {
        for b in &set.records[..i] {
            assert_ne!(a.demonstration.scene.start, b.demonstration.scene.start);
        }
    }
}

#[test]
fn generation_is_deterministic_and_subsets_reproduce_the_set() {
    let set = small_set();
    let find = |task: Task, user: usize, index: usize| {
        set.records
            .iter()
            .find(|o| o.task == task && o.user == user && o.index == index)
            .expect("in the set")
    };
    // A subset data set (one task, one user, one demonstration) from the same master seed:
    // the same demonstration, byte for byte (seeds derive from task, user and index only).
    let subset = DatasetParams {
        users: default_users().into_iter().take(1).collect(),
        demos_per_user: 1,
        tasks: vec![Task::CanMoving],
        ..small_params(7)
    }
    .validate()
    .expect("params");
    let again = generate_dataset(&Arm::wam(), &subset).expect("subset");
    assert_eq!(again.records.len(), 1);
    let (r, original) = (&again.records[0], find(Task::CanMoving, 0, 0));
    assert_eq!(
        r.demonstration.trajectory.to_csv(),
        original.demonstration.trajectory.to_csv()
    );
    assert_eq!(
        r.demonstration.scene.to_json(),
        original.demonstration.scene.to_json()
    );
    assert_eq!(r.attempts, original.attempts);
    // One demonstration directly from its derived seed: identical again.
    let arm = Arm::wam();
    let d = Demonstrator::new(
        arm,
        SceneParams::default().validate().expect("scene"),
        DemoParams::default().validate().expect("demo"),
    );
    let user = &default_users()[1];
    let name = demo_name(Task::ApproachLeft, 1, 1);
    let a = d
        .demonstrate(
            Task::ApproachLeft,
            user,
            demo_seed(7, Task::ApproachLeft, 1, 1),
            &name,
        )
        .expect("a");
    let original = find(Task::ApproachLeft, 1, 1);
    assert_eq!(a.demonstration, original.demonstration);
    assert_eq!(
        a.demonstration.trajectory.to_csv(),
        original.demonstration.trajectory.to_csv()
    );
    // Another master seed gives another demonstration.
    let b = d
        .demonstrate(
            Task::ApproachLeft,
            user,
            demo_seed(8, Task::ApproachLeft, 1, 1),
            &name,
        )
        .expect("b");
    assert_ne!(
        a.demonstration.trajectory.to_csv(),
        b.demonstration.trajectory.to_csv()
    );
    assert_ne!(a.demonstration.scene, b.demonstration.scene);
}

#[test]
fn datasets_save_and_reload_losslessly() {
    let set = small_set();
    let dir = temp_dir("demo-dataset");
    write_dataset(&dir, set).expect("write");
    let back = load_dataset(&dir).expect("load");
    assert_eq!(&back, set);
    // The files are the crate's recorded-demonstration pairs, one folder per task.
    let r = &set.records[0];
    let csv = std::fs::read_to_string(
        dir.join(r.task.name())
            .join(format!("{}.csv", r.demonstration.name)),
    )
    .expect("csv");
    assert_eq!(csv, r.demonstration.trajectory.to_csv());
    let pairs = domains_wam::load_demonstrations(&dir.join("can-moving"), Arm::wam().limits())
        .expect("folder of pairs");
    assert_eq!(pairs.len(), 4);
    std::fs::remove_dir_all(&dir).ok();
}

/// A tiny hand-made data set (no planning), for the error tests.
fn tiny_set() -> Dataset {
    let arm = Arm::wam();
    let params = SceneParams::default().validate().expect("params");
    let records = [Task::ApproachLeft, Task::CanMoving]
        .into_iter()
        .enumerate()
        .map(|(i, task)| {
            let mut scene = generate_scene(&arm, task, &params, i as u64).expect("scene");
            let name = demo_name(task, 0, 0);
            scene.name.clone_from(&name);
            let trajectory =
                Trajectory::straight(&scene.start, &scene.goal, 50, 4.9).expect("straight");
            DemoRecord {
                task,
                user: 0,
                index: 0,
                attempts: 2,
                demonstration: Demonstration {
                    name,
                    scene,
                    trajectory,
                },
            }
        })
        .collect();
    Dataset {
        seed: 1,
        dt: 0.1,
        users: default_users(),
        records,
    }
}

#[test]
fn broken_dataset_files_are_typed_errors() {
    let set = tiny_set();
    let fresh = |tag: &str| {
        let dir = temp_dir(tag);
        write_dataset(&dir, &set).expect("write");
        assert_eq!(load_dataset(&dir).expect("load"), set);
        dir
    };
    // No manifest.
    let dir = fresh("demo-no-manifest");
    std::fs::remove_file(dir.join(MANIFEST_FILE)).expect("rm");
    assert!(
        matches!(load_dataset(&dir), Err(Error::Io { path, .. }) if path.ends_with(MANIFEST_FILE))
    );
    // A truncated manifest: JSON error with a position.
    let dir = fresh("demo-truncated");
    let m = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&m).expect("read");
    std::fs::write(&m, &text[..text.len() / 2]).expect("write");
    assert!(matches!(load_dataset(&dir), Err(Error::Json { line, .. }) if line > 1));
    // A listed trajectory missing.
    let dir = fresh("demo-missing-csv");
    let csv = dir.join("can-moving").join("can-moving-u0-00.csv");
    std::fs::remove_file(&csv).expect("rm");
    assert!(matches!(load_dataset(&dir), Err(Error::Io { path, .. }) if path == csv));
    // A trajectory off the manifest's time grid.
    let dir = fresh("demo-off-grid");
    let csv = dir.join("approach-left").join("approach-left-u0-00.csv");
    let text = std::fs::read_to_string(&csv).expect("read");
    std::fs::write(&csv, text.replacen("\n0.1,", "\n0.15,", 1)).expect("write");
    assert!(
        matches!(load_dataset(&dir), Err(Error::Layout { path, what }) if path == csv && what.contains("sample 1"))
    );
    // A scene of another task than listed.
    let dir = fresh("demo-wrong-task");
    let scene = dir.join("approach-left").join("approach-left-u0-00.json");
    let text = std::fs::read_to_string(&scene).expect("read");
    std::fs::write(
        &scene,
        text.replace("\"approach-left\"", "\"approach-right\""),
    )
    .expect("write");
    assert!(matches!(load_dataset(&dir), Err(Error::Layout { path, .. }) if path == scene));
    // A malformed CSV row: the trajectory reader's error with file and line.
    let dir = fresh("demo-bad-row");
    let csv = dir.join("can-moving").join("can-moving-u0-00.csv");
    let text = std::fs::read_to_string(&csv).expect("read");
    let mut lines: Vec<&str> = text.lines().collect();
    lines[3] = "0.2,1,2";
    std::fs::write(&csv, lines.join("\n")).expect("write");
    assert!(matches!(load_dataset(&dir), Err(Error::Parse { path, line: 4, .. }) if path == csv));
    for tag in [
        "demo-no-manifest",
        "demo-truncated",
        "demo-missing-csv",
        "demo-off-grid",
        "demo-wrong-task",
        "demo-bad-row",
    ] {
        std::fs::remove_dir_all(temp_dir(tag)).ok();
    }
    // Writing refuses inconsistent records.
    let mut bad = set.clone();
    bad.records[0].task = Task::CanMoving;
    assert!(matches!(
        write_dataset(&temp_dir("demo-bad-write"), &bad),
        Err(Error::InvalidParameter { name: "task", .. })
    ));
    let mut bad = set;
    bad.records[1].user = 9;
    assert!(matches!(
        write_dataset(&temp_dir("demo-bad-write"), &bad),
        Err(Error::InvalidParameter { name: "user", .. })
    ));
    std::fs::remove_dir_all(temp_dir("demo-bad-write")).ok();
}

#[test]
fn end_effector_paths_follow_the_kinematics() {
    let arm = Arm::wam();
    let set = small_set();
    let paths = set.ee_paths(&arm, Task::ApproachRight);
    assert_eq!(paths.len(), 4);
    for ((user, path), r) in paths.iter().zip(set.task(Task::ApproachRight)) {
        assert_eq!(*user, r.user);
        let traj = &r.demonstration.trajectory;
        assert_eq!(path.len(), traj.len());
        assert_eq!(*path, ee_path(&arm, traj));
        let goal = arm
            .frames(&r.demonstration.scene.goal)
            .end_effector()
            .origin;
        let last = path[path.len() - 1];
        assert!((0..3).all(|i| (last[i] - goal[i]).abs() < 1e-12));
        // Consecutive samples are close: a smooth path, not a jump.
        assert!(path.windows(2).all(|w| {
            (0..3)
                .map(|i| (w[1][i] - w[0][i]).powi(2))
                .sum::<f64>()
                .sqrt()
                < 0.1
        }));
    }
}

#[test]
fn exhausted_budgets_and_bad_parameters_are_errors() {
    let arm = Arm::wam();
    // Bounds no motion can meet: every attempt is rejected and counted.
    let impossible = DemoParams {
        max_velocity: 1e-3,
        plans_per_scene: 2,
        max_scenes: 2,
        iterations: 2,
        shortcut_rounds: 1,
        ..DemoParams::default()
    }
    .validate()
    .expect("params");
    let d = Demonstrator::new(
        arm.clone(),
        SceneParams::default().validate().expect("scene"),
        impossible,
    );
    let err = d
        .demonstrate(Task::ApproachRight, &default_users()[1], 3, "x")
        .expect_err("impossible");
    assert!(
        matches!(&err, Error::Demonstration { what, .. } if what.contains("all 4 attempts") && what.contains("too fast")),
        "{err}"
    );

    let bad = |p: DemoParams| p.validate().is_err();
    assert!(bad(DemoParams {
        dt: 0.0,
        ..DemoParams::default()
    }));
    assert!(bad(DemoParams {
        min_steps: 200,
        ..DemoParams::default()
    }));
    assert!(bad(DemoParams {
        side_window: 1.5,
        ..DemoParams::default()
    }));
    assert!(bad(DemoParams {
        smooth_weight: f64::NAN,
        ..DemoParams::default()
    }));
    assert!(bad(DemoParams {
        iterations: 0,
        ..DemoParams::default()
    }));
    assert!(bad(DemoParams {
        edge_tilt: 2.0,
        ..DemoParams::default()
    }));
    let bad_set = |p: DatasetParams| p.validate().is_err();
    assert!(bad_set(DatasetParams {
        users: vec![],
        ..DatasetParams::default()
    }));
    assert!(bad_set(DatasetParams {
        demos_per_user: 0,
        ..DatasetParams::default()
    }));
    assert!(bad_set(DatasetParams {
        tasks: vec![Task::CanMoving, Task::CanMoving],
        ..DatasetParams::default()
    }));
    let mut users = default_users();
    users[2].clearance = 0.5;
    assert!(bad_set(DatasetParams {
        users,
        ..DatasetParams::default()
    }));
    // A user with a bad style is refused by the demonstrator too.
    let mut user = default_users()[0].clone();
    user.tremor = -1.0;
    let d = Demonstrator::new(
        arm,
        SceneParams::default().validate().expect("scene"),
        DemoParams::default().validate().expect("demo"),
    );
    assert!(matches!(
        d.demonstrate(Task::ApproachLeft, &user, 1, "x"),
        Err(Error::InvalidParameter { name: "tremor", .. })
    ));
}

/// The thesis-sized set: 3 tasks x 4 users x 16 demonstrations, every one valid, well under
/// a minute on 2 cores. Run with
/// `cargo test --release -p domains-wam --test demonstrators -- --ignored`.
#[test]
#[ignore = "thesis-sized set; a few seconds in release, minutes in debug"]
fn full_set_is_valid_and_fast() {
    let arm = Arm::wam();
    let params = DatasetParams::default().validate().expect("params");
    let started = std::time::Instant::now();
    let set = generate_dataset(&arm, &params).expect("full set");
    let secs = started.elapsed().as_secs_f64();
    assert_eq!(set.records.len(), 192);
    for r in &set.records {
        check_record(&arm, r, set.dt);
    }
    let attempts: usize = set.records.iter().map(|r| r.attempts).sum();
    println!("192 demonstrations in {secs:.2} s, {attempts} attempts");
    assert!(secs < 60.0, "{secs} s");
}
