//! End-to-end generation: read back exactly, determinism across thread counts, resume,
//! cancellation and recipe mismatch.

use std::path::{Path, PathBuf};

use capgrasp_dataset::format::{Dataset, DecidingStage, ObjectData, Split};
use capgrasp_dataset::generate::make_object;
use capgrasp_dataset::{DatasetError, ObjectSource, Recipe, generate};
use capgrasp_models::task::{CancelFlag, Silent};

/// The blobs vendored for the tests (tests/data/README.md).
const BLOBS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/objects/random");

fn recipe() -> Recipe {
    let mut r = Recipe {
        seed: 5,
        train: vec![
            ObjectSource::Procedural { count: 3 },
            ObjectSource::Directory {
                path: PathBuf::from(BLOBS),
                scale: 0.015,
                skip: 10,
                limit: Some(1),
                require_closed: true,
            },
        ],
        held_out: vec![ObjectSource::Procedural { count: 1 }],
        grasps_per_object: 24,
        views_per_object: 2,
        physics_fraction: 0.5,
        ..Recipe::default()
    };
    r.camera.points = 256;
    r
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir.join("objects"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    out.sort();
    out
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn generate_read_back_resume_and_determinism() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let r = recipe();
    let ra = in_pool(1, || generate(&r, &a, &Silent)).unwrap();
    assert_eq!((ra.objects, ra.generated, ra.skipped), (5, 5, 0));
    let rb = in_pool(2, || generate(&r, &b, &Silent)).unwrap();
    assert_eq!(rb.generated, 5);
    // Same bytes whatever the thread count.
    assert_eq!(files(&a), files(&b));
    assert_eq!(
        std::fs::read(a.join("manifest.json")).unwrap(),
        std::fs::read(b.join("manifest.json")).unwrap()
    );
    assert_eq!(ra.stats, rb.stats);

    // Read back exactly what was made.
    let ds = Dataset::open(&a).unwrap();
    assert_eq!(ds.manifest.split(Split::Train).count(), 4);
    assert_eq!(ds.manifest.split(Split::HeldOut).count(), 1);
    let first = &ds.manifest.objects[0];
    let fresh = make_object(first, &r, &Silent).unwrap();
    let stored = ds.object(first).unwrap();
    assert_eq!(fresh, stored);
    assert_eq!(stored.grasps.len(), 24);
    assert_eq!(stored.views.len(), 2);
    assert!(stored.views.iter().all(|v| v.cloud.len() == 256));
    let stats = &ra.stats;
    assert_eq!(stats.completed, 5);
    assert_eq!(stats.train.grasps + stats.held_out.grasps, 5 * 24);
    // Some objects went through physics, some only through the analytic stage.
    let stages: Vec<_> = ds.manifest.objects.iter().map(|o| o.label_stage).collect();
    assert!(stages.contains(&capgrasp_sim::Stage::Analytic));
    let all: Vec<ObjectData> = ds
        .manifest
        .objects
        .iter()
        .map(|o| ds.object(o).unwrap())
        .collect();
    assert!(
        all.iter().flat_map(|d| &d.grasps).any(|g| g.success),
        "some candidate succeeds"
    );
    assert!(
        all.iter()
            .flat_map(|d| &d.grasps)
            .any(|g| g.stage == DecidingStage::Analytic)
    );

    // Resume: a lost file and a stale partial file; only the lost object is redone.
    let victim = ds.manifest.objects[2].file(&a);
    let before = std::fs::read(&victim).unwrap();
    std::fs::remove_file(&victim).unwrap();
    std::fs::write(victim.with_extension("npz.partial"), b"half").unwrap();
    let again = generate(&r, &a, &Silent).unwrap();
    assert_eq!((again.generated, again.skipped), (1, 4));
    assert_eq!(std::fs::read(&victim).unwrap(), before);

    // Another recipe into the same folder is refused.
    let mut other = r.clone();
    other.seed = 6;
    assert!(matches!(
        generate(&other, &a, &Silent),
        Err(DatasetError::RecipeMismatch(_))
    ));

    // Cancellation stops the run with Cancelled.
    let flag = CancelFlag::default();
    flag.cancel();
    assert!(matches!(
        generate(&r, &tmp.path().join("c"), &flag),
        Err(DatasetError::Cancelled(_))
    ));
}

#[test]
fn training_set_loads() {
    let tmp = tempfile::tempdir().unwrap();
    let mut r = recipe();
    r.train.truncate(1);
    r.held_out.clear();
    r.physics_fraction = 0.0;
    generate(&r, tmp.path(), &Silent).unwrap();
    let set =
        capgrasp_dataset::training::load_training_set(tmp.path(), Split::Train, &Silent).unwrap();
    assert_eq!(set.objects.len(), 3);
    for o in &set.objects {
        assert_eq!(o.views.len(), 2);
        assert_eq!(o.grasps.len() + o.hard_negatives.len(), 24);
    }
}

#[test]
fn bad_recipes_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let mut r = recipe();
    r.grasps_per_object = 0;
    assert!(matches!(
        generate(&r, tmp.path(), &Silent),
        Err(DatasetError::BadInput(_))
    ));
    assert!(ObjectSource::parse("procedural:many", 1.0).is_err());
    assert!(ObjectSource::parse("/no/such/folder", 1.0).is_err());
    assert!(Dataset::open(tmp.path()).is_err());
}

#[test]
fn the_sim_labeler_reproduces_the_stored_labels_and_trains_the_discriminator() {
    use capgrasp_dataset::training::{Network, load_training_set_with_labeler, train_network};
    use capgrasp_models::train::GraspLabeler;
    let tmp = tempfile::tempdir().unwrap();
    let mut r = recipe();
    r.train.truncate(1);
    r.held_out.clear();
    // Analytic labels do not depend on the evaluator's seed: relabelling must agree.
    r.physics_fraction = 0.0;
    generate(&r, tmp.path(), &Silent).unwrap();
    let (set, labeler) = load_training_set_with_labeler(tmp.path(), Split::Train, &Silent).unwrap();
    for (i, o) in set.objects.iter().enumerate() {
        assert_eq!(labeler.label(i, &o.grasps), o.success, "{}", o.name);
    }
    let out = tmp.path().join("weights");
    let config = serde_json::json!({
        "training": {"epochs": 1, "batch_size": 4, "samples_per_epoch": 8, "validation_samples": 4},
        "perturbed_per_object": 4
    });
    let run = train_network(
        Network::Discriminator,
        tmp.path(),
        Some(&config),
        &out,
        false,
        &Silent,
    )
    .unwrap();
    assert_eq!(run.report.epochs.len(), 1);
    assert!(out.join("discriminator.safetensors").is_file());
    // A config with a typo is the caller's fault.
    let bad = serde_json::json!({"training": {"epochs": "many"}});
    let err = train_network(
        Network::Sampler,
        tmp.path(),
        Some(&bad),
        &out,
        false,
        &Silent,
    )
    .unwrap_err();
    assert!(err.is_bad_input(), "{err}");
}

#[test]
fn a_families_recipe_holds_out_whole_families_and_stores_fused_scans() {
    use capgrasp_dataset::Family;
    use capgrasp_dataset::objects::ObjectSpec;
    let mut r = Recipe::generalisation(4, 1);
    r.grasps_per_object = 16;
    r.views_per_object = 1;
    r.fused_views_per_object = 2;
    r.physics_fraction = 0.0;
    r.camera.points = 128;
    let (entries, excluded) = r.expand().unwrap();
    assert!(excluded.is_empty());
    let family = |e: &capgrasp_dataset::ObjectEntry| match &e.source {
        ObjectSpec::Family { family, .. } => *family,
        other => panic!("not a family object: {other:?}"),
    };
    let train: Vec<_> = entries.iter().filter(|e| e.split == Split::Train).collect();
    let held: Vec<_> = entries
        .iter()
        .filter(|e| e.split == Split::HeldOut)
        .collect();
    assert_eq!(train.len(), 4);
    assert_eq!(held.len(), 2 * Family::HELD_OUT.len());
    assert!(train.iter().all(|e| !Family::HELD_OUT.contains(&family(e))));
    for f in Family::HELD_OUT {
        assert!(
            held.iter().any(|e| family(e) == f),
            "{f:?} is in the held-out split"
        );
    }
    // Unseen seeds of trained families: no (family, seed) is in both splits.
    for t in &train {
        assert!(held.iter().all(|h| h.source != t.source));
    }

    let tmp = tempfile::tempdir().unwrap();
    let mut small = r.clone();
    small.held_out.truncate(1);
    small.held_out[0] = ObjectSource::Families {
        families: vec![Family::Cup],
        count: 1,
    };
    let report = generate(&small, tmp.path(), &Silent).unwrap();
    assert_eq!(report.generated, 5);
    let ds = Dataset::open(tmp.path()).unwrap();
    for entry in ds.completed() {
        let data = ds.object(entry).unwrap();
        assert_eq!(
            data.views.len(),
            1 + 2,
            "{}: camera + fused views",
            entry.name
        );
        assert!(data.views.iter().all(|v| v.cloud.len() == 128));
    }
}
