//! The benchmark runner on a small synthetic case: a 4 x 4 x 6 cm box, reference
//! grasps from a separate antipodal run as ground truth, the `antipodal` method, two
//! sectors and a few grasps per sector.

use std::collections::HashSet;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use capgrasp_methods::benchmark::{
    self, BenchConfig, BenchError, BenchObject, ResultsDir, UnitRecord,
};
use capgrasp_methods::method::{Method, ObjectInput, SampleRequest};
use capgrasp_methods::{Registry, antipodal::Antipodal, sector_of};
use capgrasp_models::Cone;
use capgrasp_models::task::{Silent, Task};
use capgrasp_sim::Stage;
use nalgebra::{Isometry3, Point3, Vector3};

const HALF: [f64; 3] = [0.02, 0.02, 0.03];

fn box_cloud() -> Vec<Point3<f32>> {
    let h = HALF.map(|v| v as f32);
    let steps = 12;
    let mut pts = Vec::new();
    for i in 0..=steps {
        for j in 0..=steps {
            let u = i as f32 / steps as f32 * 2.0 - 1.0;
            let v = j as f32 / steps as f32 * 2.0 - 1.0;
            for s in [-1.0f32, 1.0] {
                pts.push(Point3::new(s * h[0], u * h[1], v * h[2]));
                pts.push(Point3::new(u * h[0], s * h[1], v * h[2]));
                pts.push(Point3::new(u * h[0], v * h[1], s * h[2]));
            }
        }
    }
    pts
}

/// The box, in a sampling frame shifted and turned from the object frame so frame
/// mistakes would show (grasps simulated in the wrong frame collide or miss).
fn box_object() -> BenchObject {
    let mesh = capgrasp_sim::ObjectMesh::cuboid(Point3::origin(), Vector3::from(HALF)).unwrap();
    let frame = Isometry3::new(Vector3::new(0.1, -0.2, 0.05), Vector3::new(0.0, 0.0, 0.3));
    let cloud: Vec<Point3<f32>> = box_cloud()
        .iter()
        .map(|p| (frame * p.cast::<f64>()).cast::<f32>())
        .collect();
    let input = ObjectInput {
        cloud,
        normals: None,
        mesh: None,
    };
    // Ground truth: every direction allowed, another seed than any unit's.
    let reference = Antipodal::default()
        .sample(
            &input,
            &SampleRequest {
                cone: Cone::from_degrees(Vector3::y(), 180.0).unwrap(),
                n: 300,
                seed: 12345,
            },
            &Silent,
        )
        .unwrap();
    let truth = reference.grasps.iter().map(|g| g.grasp).collect();
    BenchObject::new("box", mesh, frame, input, truth).unwrap()
}

/// The two sectors holding the most ground truth.
fn busiest_sectors(o: &BenchObject) -> Vec<usize> {
    let mut counts: Vec<(usize, usize)> =
        (0..32).map(|s| (o.ground_truth_in(s).len(), s)).collect();
    counts.sort_by(|a, b| b.cmp(a));
    let mut s: Vec<usize> = counts[..2].iter().map(|c| c.1).collect();
    s.sort();
    s
}

fn config(sectors: Vec<usize>) -> BenchConfig {
    let mut c = BenchConfig {
        methods: vec!["antipodal".into()],
        alphas_deg: vec![45.0],
        grasps_per_sector: 8,
        sectors,
        seed: 7,
        ..BenchConfig::default()
    };
    c.eval.stage = Stage::Analytic;
    c
}

fn open(dir: &std::path::Path, c: &BenchConfig) -> ResultsDir {
    ResultsDir::open(dir, &c.fingerprint()).unwrap()
}

/// Records without their wall times, which are the only non-deterministic fields.
fn timeless(mut rs: Vec<UnitRecord>) -> Vec<UnitRecord> {
    for r in &mut rs {
        r.sample_ms = 0.0;
        r.eval_ms = 0.0;
    }
    rs
}

/// Trapezoid AUC written out independently of the crate's curve code.
/// (score, success, covered (object, ground-truth index) pairs).
type Judged = (f32, bool, Vec<(String, u32)>);

fn auc_by_hand(mut grasps: Vec<Judged>, ground_truth: usize) -> f64 {
    if grasps.is_empty() || ground_truth == 0 {
        return 0.0;
    }
    // Stable: ties keep the input order.
    grasps.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
    let mut seen = HashSet::new();
    let (mut ok, mut area) = (0usize, 0.0);
    let (mut x0, mut y0) = (0.0, if grasps[0].1 { 1.0 } else { 0.0 });
    for (k, (_, success, covers)) in grasps.iter().enumerate() {
        ok += *success as usize;
        for c in covers {
            seen.insert(c.clone());
        }
        let x = seen.len() as f64 / ground_truth as f64;
        let y = ok as f64 / (k + 1) as f64;
        area += (x - x0) * (y + y0) / 2.0;
        (x0, y0) = (x, y);
    }
    area
}

#[test]
fn stored_rows_and_aggregates_match_hand_computation() {
    let object = box_object();
    let sectors = busiest_sectors(&object);
    assert!(
        object.ground_truth_in(sectors[0]).len() >= 5,
        "too little ground truth"
    );
    let c = config(sectors.clone());
    let dir = tempfile::tempdir().unwrap();
    let results = open(dir.path(), &c);
    let report = benchmark::run(
        std::slice::from_ref(&object),
        &Registry::standard(None),
        &c,
        &results,
        &Silent,
    )
    .unwrap();
    assert_eq!(
        (report.units_total, report.units_run, report.units_skipped),
        (2, 2, 0)
    );

    // One line per unit in the object's file.
    let text = std::fs::read_to_string(dir.path().join("objects/box.jsonl")).unwrap();
    assert_eq!(text.lines().count(), 2);
    let rows = results.read_object("box").unwrap();
    assert_eq!(rows.iter().map(|r| r.sector).collect::<Vec<_>>(), sectors);
    for r in &rows {
        assert_eq!(r.method, "antipodal");
        assert_eq!(r.requested, 8);
        assert!(r.grasps > 0 && r.grasps <= 8, "{}", r.grasps);
        assert_eq!(r.outcomes.len(), r.grasps);
        assert_eq!(r.successes, r.outcomes.iter().filter(|o| o.success).count());
        assert_eq!(r.verdicts.values().sum::<usize>(), r.grasps);
        assert_eq!(r.ground_truth, object.ground_truth_in(r.sector).len());
        // Grasps reach the simulator in the object frame: a frame mistake (the cloud is
        // 20 cm away from the mesh) would make them close on nothing.
        assert!(r.successes * 2 >= r.grasps, "{:?}", r.verdicts);
        // The antipodal method only returns grasps inside the cone.
        assert_eq!(r.kept_ratio, Some(1.0));
        assert!(r.outcomes.iter().all(|o| o.in_cone));
        // Covered ground truth is in the unit's sector and within the coverage rule.
        for o in &r.outcomes {
            for &t in &o.covers {
                let g = &object.ground_truth[t as usize];
                assert_eq!(sector_of(&g.approach()), r.sector);
            }
        }
        let covered: HashSet<u32> = r.outcomes.iter().flat_map(|o| o.covers.clone()).collect();
        assert_eq!(r.covered, covered.len());
        let by_hand = auc_by_hand(
            r.outcomes
                .iter()
                .map(|o| {
                    (
                        o.score,
                        o.success,
                        o.covers.iter().map(|&t| ("box".into(), t)).collect(),
                    )
                })
                .collect(),
            r.ground_truth,
        );
        assert!((r.auc.unwrap() - by_hand).abs() < 1e-12);
    }
    // Some coverage happened, or this test would not test coverage.
    assert!(rows.iter().any(|r| r.covered > 0));

    // Table I row by hand.
    let row = &report.summary.table[0];
    let grasps: usize = rows.iter().map(|r| r.grasps).sum();
    let successes: usize = rows.iter().map(|r| r.successes).sum();
    assert_eq!(
        (row.grasps, row.successes, row.units),
        (grasps, successes, 2)
    );
    assert_eq!(row.success_rate, Some(successes as f64 / grasps as f64));
    assert_eq!(row.kept_ratio, Some(1.0));
    let gt: usize = rows.iter().map(|r| r.ground_truth).sum();
    assert_eq!(row.ground_truth, gt);
    let pooled: Vec<_> = rows
        .iter()
        .flat_map(|r| {
            r.outcomes.iter().map(|o| {
                (
                    o.score,
                    o.success,
                    o.covers.iter().map(|&t| ("box".to_string(), t)).collect(),
                )
            })
        })
        .collect();
    assert!((row.auc.unwrap() - auc_by_hand(pooled, gt)).abs() < 1e-12);
    let curve = &report.summary.curves[0];
    assert_eq!(curve.auc, row.auc.unwrap());
    // Table II-like row: the same object totals.
    let po = &report.summary.per_object[0];
    assert_eq!(
        (po.object.as_str(), po.grasps, po.successes),
        ("box", grasps, successes)
    );
    // The summary file is the report.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["summary"]["table"][0]["grasps"], grasps);
}

#[test]
fn resume_skips_finished_units() {
    let object = box_object();
    let sectors = busiest_sectors(&object);
    let dir = tempfile::tempdir().unwrap();
    let registry = Registry::standard(None);
    let objects = std::slice::from_ref(&object);

    let first = config(vec![sectors[0]]);
    let r1 = benchmark::run(
        objects,
        &registry,
        &first,
        &open(dir.path(), &first),
        &Silent,
    )
    .unwrap();
    assert_eq!((r1.units_run, r1.units_skipped), (1, 0));
    let stored_first = open(dir.path(), &first).read_object("box").unwrap();

    let both = config(sectors.clone());
    let results = open(dir.path(), &both);
    let r2 = benchmark::run(objects, &registry, &both, &results, &Silent).unwrap();
    assert_eq!((r2.units_run, r2.units_skipped), (1, 1));
    let rows = results.read_object("box").unwrap();
    let second = rows.iter().find(|r| r.sector == sectors[1]).unwrap();
    // Only the new unit's grasps were simulated; the old unit is untouched.
    assert_eq!(r2.grasps_evaluated, second.grasps);
    assert_eq!(
        rows.iter().find(|r| r.sector == sectors[0]).unwrap(),
        &stored_first[0]
    );

    let r3 = benchmark::run(objects, &registry, &both, &results, &Silent).unwrap();
    assert_eq!(
        (r3.units_run, r3.units_skipped, r3.grasps_evaluated),
        (0, 2, 0)
    );
    assert_eq!(r3.summary, r2.summary);

    // Other settings are refused instead of mixed in.
    let mut other = both.clone();
    other.grasps_per_sector = 9;
    let e = ResultsDir::open(dir.path(), &other.fingerprint()).unwrap_err();
    assert!(
        e.is_bad_input() && e.to_string().contains("other settings"),
        "{e}"
    );
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let object = box_object();
    let c = config(busiest_sectors(&object));
    let registry = Registry::standard(None);
    let run_with = |threads: usize| {
        let dir = tempfile::tempdir().unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let results = open(dir.path(), &c);
        let report = pool
            .install(|| {
                benchmark::run(
                    std::slice::from_ref(&object),
                    &registry,
                    &c,
                    &results,
                    &Silent,
                )
            })
            .unwrap();
        (
            timeless(results.read_object("box").unwrap()),
            report.summary,
        )
    };
    let (rows1, sum1) = run_with(1);
    let (rows2, sum2) = run_with(2);
    assert_eq!(rows1, rows2);
    assert_eq!(sum1.table[0].auc, sum2.table[0].auc);
    assert_eq!(sum1.curves, sum2.curves);
}

/// Cancels once `after` units have reported completion.
struct CancelAfter {
    after: usize,
    units: AtomicUsize,
    messages: Mutex<Vec<String>>,
}

impl Task for CancelAfter {
    fn progress(&self, _fraction: f64, message: &str) {
        if message.contains(" units (") {
            self.units.fetch_add(1, Ordering::SeqCst);
        }
        self.messages.lock().unwrap().push(message.to_string());
    }
    fn is_cancelled(&self) -> bool {
        self.units.load(Ordering::SeqCst) >= self.after
    }
}

#[test]
fn cancelling_keeps_finished_units_and_resuming_completes() {
    let object = box_object();
    let sectors = busiest_sectors(&object);
    let mut c = config(sectors);
    c.alphas_deg = vec![45.0, 90.0];
    let dir = tempfile::tempdir().unwrap();
    let results = open(dir.path(), &c);
    let registry = Registry::standard(None);
    let objects = std::slice::from_ref(&object);
    let task = CancelAfter {
        after: 1,
        units: AtomicUsize::new(0),
        messages: Mutex::new(Vec::new()),
    };
    let e = benchmark::run(objects, &registry, &c, &results, &task).unwrap_err();
    assert!(matches!(e, BenchError::Cancelled(_)), "{e}");
    let kept = results.read_object("box").unwrap().len();
    assert!((1..4).contains(&kept), "{kept} units kept");
    let r = benchmark::run(objects, &registry, &c, &results, &Silent).unwrap();
    assert_eq!((r.units_skipped, r.units_run), (kept, 4 - kept));
    assert_eq!(results.read_object("box").unwrap().len(), 4);
}

#[test]
fn unknown_and_unavailable_methods_are_bad_input() {
    let object = box_object();
    let dir = tempfile::tempdir().unwrap();
    for (name, needle) in [("nope", "antipodal"), ("capgrasp-cr", "weights")] {
        let mut c = config(vec![0]);
        c.methods = vec![name.into()];
        let e = benchmark::run(
            std::slice::from_ref(&object),
            &Registry::standard(None),
            &c,
            &open(dir.path(), &c),
            &Silent,
        )
        .unwrap_err();
        assert!(e.is_bad_input() && e.to_string().contains(needle), "{e}");
    }
}
