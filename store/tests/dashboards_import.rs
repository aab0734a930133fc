//! A benchmark results folder in the runner's layout is read and registered with the
//! same numbers, and the dashboards' queries return them.

use capgrasp_store::dashboards;
use serde_json::json;

#[tokio::test]
async fn a_results_folder_registers_with_its_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bench");
    std::fs::create_dir_all(dir.join("objects")).unwrap();
    let report = json!({
        "config": {"seed": 3, "grasps_per_sector": 20},
        "objects": ["mug"],
        "units_total": 2, "units_run": 2, "units_skipped": 0, "grasps_evaluated": 40,
        "elapsed_s": 12.5,
        "summary": {
            "table": [
                {"method": "capgrasp-cr", "alpha_deg": 30.0, "units": 1, "grasps": 20, "successes": 9,
                 "success_rate": 0.45, "kept_ratio": 1.0, "auc": 0.3125, "ground_truth": 4, "covered": 2, "sample_ms": 250.0},
                {"method": "antipodal", "alpha_deg": 30.0, "units": 1, "grasps": 0, "successes": 0,
                 "success_rate": null, "kept_ratio": null, "auc": null, "ground_truth": 0, "covered": 0, "sample_ms": 10.0}
            ],
            "per_object": [],
            "curves": [{"method": "capgrasp-cr", "alpha_deg": 30.0, "auc": 0.3125,
                        "points": [{"coverage": 0.0, "success_rate": 1.0}, {"coverage": 0.5, "success_rate": 0.45}]}]
        }
    });
    std::fs::write(dir.join("summary.json"), report.to_string()).unwrap();
    let unit = |method: &str, successes: i64| {
        json!({"object": "mug", "method": method, "alpha_deg": 30.0, "sector": 4, "seed": 1, "requested": 20,
               "grasps": 3, "successes": successes, "ground_truth": 4, "covered": 2, "kept_ratio": 1.0,
               "success_rate": 0.5, "auc": 0.3, "sample_ms": 250.0, "eval_ms": 5.0, "verdicts": {},
               "outcomes": [{"score": 0.9, "success": true, "in_cone": true, "covers": [0]},
                            {"score": 0.5, "success": false, "in_cone": false, "covers": []},
                            {"score": 0.1, "success": true, "in_cone": true, "covers": []}]})
        .to_string()
    };
    std::fs::write(
        dir.join("objects/mug.jsonl"),
        format!("{}\n{}\n", unit("capgrasp-cr", 2), unit("antipodal", 1)),
    )
    .unwrap();

    let run = dashboards::run_from_results_folder(&dir, 1, "imported").unwrap();
    assert_eq!(run.metrics.len(), 1, "the row without an AUC is left out");
    assert_eq!(run.metrics[0].curve, vec![[0.0, 1.0], [0.5, 0.45]]);
    assert_eq!(run.metrics[0].sampling_time_s, Some(0.25));
    assert_eq!(run.results.len(), 2);
    assert_eq!(run.results[0].kept, 2);
    assert!(!run.partial);

    let db = capgrasp_store::connect(&format!("sqlite://{}", tmp.path().join("t.db").display()))
        .await
        .unwrap();
    let user = capgrasp_store::users::create_user(&db, "u", None, false)
        .await
        .unwrap();
    let project = capgrasp_store::projects::create_project(&db, "p", "", user.id)
        .await
        .unwrap();
    let run = dashboards::NewBenchmarkRun {
        project_id: project.id,
        ..run
    };
    let id = dashboards::register_benchmark_run(&db, &run, Some(user.id))
        .await
        .unwrap();
    let metrics = dashboards::benchmark_metrics(&db, id, None, None)
        .await
        .unwrap();
    assert_eq!(metrics[0].auc, 0.3125);
    let table2 = dashboards::object_breakdown(&db, id, None, None, None)
        .await
        .unwrap();
    assert_eq!(
        table2
            .iter()
            .map(|r| (r.method.as_str(), r.successes))
            .collect::<Vec<_>>(),
        vec![("antipodal", 1), ("capgrasp-cr", 2)]
    );
    // A second registration of the same unit twice is refused with a clear message.
    let mut dup = run.clone();
    dup.results.push(dup.results[0].clone());
    let err = dashboards::register_benchmark_run(&db, &dup, None)
        .await
        .unwrap_err();
    assert!(err.to_string().contains("share an object"), "{err}");
    // A missing folder is an error, not a panic.
    assert!(dashboards::run_from_results_folder(&tmp.path().join("nope"), 1, "x").is_err());
}
