//! The generalisation suite end to end on a tiny shape-family dataset: every part runs,
//! the table has a row per group, cloud, method and alpha, and a cancelled run resumes
//! without redoing stored units.

use std::sync::atomic::{AtomicUsize, Ordering};

use capgrasp_dataset::{ObjectSource, Recipe, generate};
use capgrasp_methods::Registry;
use capgrasp_methods::benchmark::suite::part_dir;
use capgrasp_methods::benchmark::{BenchError, CloudSource, SuiteConfig, SuiteGroup, run_suite};
use capgrasp_models::task::{Silent, Task};
use capgrasp_sim::Stage;

fn tiny_dataset(dir: &std::path::Path) {
    let mut r = Recipe::generalisation(0, 1);
    r.train = vec![ObjectSource::Procedural { count: 1 }];
    r.grasps_per_object = 12;
    r.views_per_object = 1;
    r.fused_views_per_object = 1;
    r.physics_fraction = 0.0;
    r.camera.points = 256;
    generate(&r, dir, &Silent).unwrap();
}

fn config() -> SuiteConfig {
    let mut c = SuiteConfig::new(vec!["antipodal".into()], 3);
    c.bench.grasps_per_sector = 6;
    c.bench.sectors = vec![9];
    c.bench.eval.stage = Stage::Analytic;
    c.max_objects = Some(2);
    c
}

/// Cancels once `after` progress reports have come in.
struct CancelAfter {
    seen: AtomicUsize,
    after: usize,
}

impl Task for CancelAfter {
    fn progress(&self, _fraction: f64, _message: &str) {
        self.seen.fetch_add(1, Ordering::Relaxed);
    }
    fn is_cancelled(&self) -> bool {
        self.seen.load(Ordering::Relaxed) >= self.after
    }
}

#[test]
fn the_suite_writes_one_row_per_group_cloud_method_and_alpha_and_resumes_after_cancel() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, out) = (tmp.path().join("data"), tmp.path().join("suite"));
    tiny_dataset(&data);
    let registry = Registry::standard(None);
    let config = config();

    let cancel = CancelAfter {
        seen: AtomicUsize::new(0),
        after: 6,
    };
    let first = run_suite(&data, &registry, &config, &out, &cancel);
    assert!(matches!(first, Err(BenchError::Cancelled(_))), "{first:?}");
    let stored_before: usize = std::fs::read_dir(
        part_dir(&out, SuiteGroup::HeldOutFamilies, CloudSource::View).join("objects"),
    )
    .unwrap()
    .count();
    assert!(
        stored_before >= 1,
        "the cancelled run kept its finished units"
    );
    assert!(!out.join("suite.json").exists());

    let report = run_suite(&data, &registry, &config, &out, &Silent).unwrap();
    assert!(out.join("suite.json").exists());
    // 2 groups x 2 clouds x 1 method x 2 alphas.
    assert_eq!(report.rows.len(), 8);
    for group in SuiteGroup::ALL {
        for cloud in [CloudSource::View, CloudSource::Fused] {
            let rows: Vec<_> = report
                .rows
                .iter()
                .filter(|r| r.group == group && r.cloud == cloud)
                .collect();
            assert_eq!(rows.len(), 2, "{group:?} {cloud:?}");
            assert!(
                rows.iter()
                    .all(|r| r.objects == 2 && r.method == "antipodal")
            );
        }
    }
    let table = report.markdown_table();
    assert_eq!(table.lines().count(), 2 + 8, "{table}");
    assert!(table.contains("fused scan") && table.contains("depth view"));
    // Rerunning finds everything stored.
    let again = run_suite(&data, &registry, &config, &out, &Silent).unwrap();
    assert_eq!(again.rows, report.rows);
}

#[test]
fn a_dataset_without_family_objects_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let r = Recipe {
        train: vec![ObjectSource::Procedural { count: 1 }],
        held_out: vec![ObjectSource::Procedural { count: 1 }],
        grasps_per_object: 8,
        views_per_object: 1,
        physics_fraction: 0.0,
        ..Recipe::default()
    };
    generate(&r, &data, &Silent).unwrap();
    let e = run_suite(
        &data,
        &Registry::standard(None),
        &config(),
        &tmp.path().join("out"),
        &Silent,
    )
    .unwrap_err();
    assert!(e.is_bad_input());
    assert!(e.to_string().contains("--preset generalisation"), "{e}");
}
