//! The held-out discriminator measurement on a tiny dataset with tiny trained weights.

use capgrasp_dataset::format::{Dataset, DecidingStage, Split};
use capgrasp_dataset::training::{Network, train_network};
use capgrasp_dataset::{ObjectSource, Recipe, generate};
use capgrasp_methods::benchmark::discriminator_auc;
use capgrasp_models::sampler::Sampler;
use capgrasp_models::task::Silent;

#[test]
fn every_held_out_label_is_scored_once() {
    let tmp = tempfile::tempdir().unwrap();
    let mut recipe = Recipe {
        seed: 3,
        train: vec![ObjectSource::Procedural { count: 2 }],
        held_out: vec![ObjectSource::Procedural { count: 2 }],
        grasps_per_object: 30,
        views_per_object: 2,
        physics_fraction: 1.0,
        ..Recipe::default()
    };
    recipe.camera.points = 256;
    let data = tmp.path().join("data");
    generate(&recipe, &data, &Silent).unwrap();
    let weights = tmp.path().join("weights");
    let tiny = serde_json::json!({
        "training": {"epochs": 1, "batch_size": 4, "samples_per_epoch": 8, "validation_samples": 4, "validation_fraction": 0.0}
    });
    for network in [Network::Sampler, Network::Discriminator] {
        train_network(network, &data, Some(&tiny), &weights, false, &Silent).unwrap();
    }
    let sampler = Sampler::load(&weights).unwrap();
    let report = discriminator_auc(&data, &sampler, None, usize::MAX, &Silent).unwrap();
    assert_eq!(report.objects, 2);
    assert_eq!(report.grasps, 60);
    assert_eq!(report.per_object.iter().map(|o| o.1).sum::<usize>(), 60);
    // The seeded dataset holds successes and failures, so the AUC is defined.
    let auc = report.auc.expect("both classes among the held-out grasps");
    assert!((0.0..=1.0).contains(&auc), "{auc}");
    // The contact subset is exactly the grasps the physics stage decided.
    let dataset = Dataset::open(&data).unwrap();
    let physics_decided: usize = dataset
        .completed()
        .filter(|e| e.split == Split::HeldOut)
        .map(|e| {
            let object = dataset.object(e).unwrap();
            object
                .grasps
                .iter()
                .filter(|g| g.stage == DecidingStage::Physics)
                .count()
        })
        .sum();
    assert!(physics_decided > 0, "physics labels some held-out grasps");
    assert_eq!(report.contact_grasps, physics_decided);
    // Limits apply; a folder without a dataset is the caller's error.
    let one = discriminator_auc(&data, &sampler, Some(1), 10, &Silent).unwrap();
    assert_eq!((one.objects, one.grasps), (1, 10));
    assert!(discriminator_auc(tmp.path(), &sampler, None, 10, &Silent).is_err());
}
