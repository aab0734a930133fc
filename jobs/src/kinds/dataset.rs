//! `generate-dataset`: a labelled grasp dataset made by `capgrasp_dataset::generate` (the
//! function behind `capgrasp dataset generate`) in the job's project's folder,
//! `<data_dir>/projects/<project>/datasets/<name>` (see [`project_dir`]).
//!
//! The recipe is given in full (the CLI's default recipe is `Recipe::default_recipe`,
//! procedural objects only). Mesh sources name paths relative to the data folder,
//! outside the folders the server keeps itself (uploads, projects' data), so a job can
//! read only what the operator put there. The generator writes each object
//! file atomically and resumes a folder made from the same recipe, so a cancelled job
//! leaves a partial dataset that the next job with the same recipe completes.

use std::path::{Component, Path, PathBuf};

use serde::Deserialize;
use serde_json::{Value, json};

use capgrasp_dataset::{DatasetError, ObjectSource, Recipe, generate, stats};
use capgrasp_models::task::Task;

use crate::context::JobContext;
use crate::kind::{CommitContext, JobFailure, JobKind};

/// Folders of the data folder that the server owns: mesh sources may not name them, so
/// a recipe cannot read uploads or another project's datasets and weights.
const SERVER_FOLDERS: [&str; 5] = ["blobs", "projects", "datasets", "weights", "benchmarks"];

/// The folder that holds a project's datasets and weights: `<data_dir>/projects/<id>`
/// for a job in project `<id>`, `<data_dir>` itself for a job outside projects (enqueued
/// by operator tooling; the API places every job in a project). Names are therefore
/// per project: two projects' datasets called `d` are two folders, and a job can
/// neither read nor replace another project's.
pub fn project_dir(data_dir: &Path, project: Option<&str>) -> Result<PathBuf, String> {
    match project {
        None => Ok(data_dir.to_path_buf()),
        Some(p) => match p.parse::<i64>() {
            Ok(id) if id > 0 && id.to_string() == p => {
                Ok(data_dir.join("projects").join(id.to_string()))
            }
            _ => Err(format!(
                "datasets and weights are kept per project, and {p:?} is not a project id"
            )),
        },
    }
}

/// Longest dataset or weights name.
pub const MAX_NAME_LEN: usize = 64;

/// Checks a folder name chosen by a client: `[a-z0-9_-]{1,64}`, so it can never leave
/// its parent folder.
pub(crate) fn check_name(what: &str, name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{name:?} is not a {what}: use 1 to {MAX_NAME_LEN} characters of a-z, 0-9, '_' and '-'"
        ))
    }
}

pub struct GenerateDataset {
    data_dir: PathBuf,
}

impl GenerateDataset {
    /// Datasets go to `<project folder>/datasets/<name>` ([`project_dir`]); mesh sources
    /// are read relative to `data_dir`.
    pub fn new(data_dir: &Path) -> Self {
        Self {
            data_dir: data_dir.to_path_buf(),
        }
    }

    /// Where the dataset `name` of a job in `project` lives.
    pub fn dataset_dir(&self, project: Option<&str>, name: &str) -> Result<PathBuf, String> {
        check_name("dataset name", name)?;
        Ok(datasets_dir(&self.data_dir, project)?.join(name))
    }

    /// The recipe with its mesh paths resolved against the data folder.
    fn resolve(&self, mut recipe: Recipe) -> Recipe {
        for source in recipe.train.iter_mut().chain(recipe.held_out.iter_mut()) {
            match source {
                ObjectSource::Directory { path, .. } | ObjectSource::File { path, .. } => {
                    *path = self.data_dir.join(&*path);
                }
                ObjectSource::Procedural { .. } | ObjectSource::Families { .. } => {}
            }
        }
        recipe
    }
}

/// The datasets folder of a job in `project`.
pub(crate) fn datasets_dir(data_dir: &Path, project: Option<&str>) -> Result<PathBuf, String> {
    Ok(project_dir(data_dir, project)?.join("datasets"))
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenerateDatasetPayload {
    /// Folder name under the project's `datasets` folder.
    pub name: String,
    /// A `capgrasp_dataset::Recipe` (missing fields take its defaults), with at least one
    /// object source: `{"type": "procedural", "count": N}`, or `directory` / `file`
    /// sources whose `path` is relative to the data folder.
    pub recipe: Recipe,
    /// Keep the objects an earlier run with the same recipe made (default). `false`
    /// deletes the project's folder of that name first.
    #[serde(default = "yes")]
    pub resume: bool,
}

pub struct Generated {
    name: String,
    partial: bool,
    report: Value,
}

fn check_source_path(path: &Path) -> Result<(), String> {
    let plain = !path.as_os_str().is_empty()
        && path.components().all(|c| matches!(c, Component::Normal(_)));
    if !plain {
        return Err(format!(
            "object path {:?} must be relative to the server's data folder, without '..'",
            path.display().to_string()
        ));
    }
    let first = path.components().next().map(|c| c.as_os_str());
    if let Some(folder) = SERVER_FOLDERS.iter().find(|f| first == Some(f.as_ref())) {
        return Err(format!(
            "object path {:?} is in the server's own {folder:?} folder; put meshes elsewhere in the data folder",
            path.display().to_string()
        ));
    }
    Ok(())
}

fn dataset_failure(e: DatasetError) -> JobFailure {
    match e {
        DatasetError::Cancelled(_) => JobFailure::Cancelled,
        // Disk trouble may pass; everything else (bad recipe, unreadable mesh, a folder
        // holding another recipe's dataset, corrupt files) will not.
        DatasetError::Io { .. } => JobFailure::retryable(e),
        other => JobFailure::permanent(other),
    }
}

impl JobKind for GenerateDataset {
    type Payload = GenerateDatasetPayload;
    type Output = Generated;

    fn name(&self) -> &'static str {
        "generate-dataset"
    }

    /// Generation already uses every core (rayon over objects), and two runs must not
    /// write one folder.
    fn concurrency_limit(&self) -> Option<u32> {
        Some(1)
    }

    fn heavy(&self) -> bool {
        true
    }

    fn validate(&self, p: &GenerateDatasetPayload, project: Option<&str>) -> Result<(), String> {
        self.dataset_dir(project, &p.name)?;
        for source in p.recipe.train.iter().chain(&p.recipe.held_out) {
            match source {
                ObjectSource::Directory { path, .. } | ObjectSource::File { path, .. } => {
                    check_source_path(path)?;
                    if !self.data_dir.join(path).exists() {
                        return Err(format!(
                            "object path {:?} does not exist in the server's data folder",
                            path.display().to_string()
                        ));
                    }
                }
                ObjectSource::Procedural { .. } | ObjectSource::Families { .. } => {}
            }
        }
        p.recipe.validate().map_err(|e| format!("recipe: {e}"))?;
        let objects: usize = p
            .recipe
            .train
            .iter()
            .chain(&p.recipe.held_out)
            .map(|s| match s {
                ObjectSource::Procedural { count } | ObjectSource::Families { count, .. } => *count,
                _ => 1,
            })
            .sum();
        if objects == 0 {
            return Err("recipe: the recipe selects no objects".into());
        }
        Ok(())
    }

    fn run(&self, p: GenerateDatasetPayload, ctx: &JobContext) -> Result<Generated, JobFailure> {
        let out = self
            .dataset_dir(ctx.project_id(), &p.name)
            .map_err(JobFailure::permanent)?;
        if !p.resume && out.exists() {
            ctx.checkpoint(0.0, "removing the earlier dataset")?;
            std::fs::remove_dir_all(&out).map_err(|e| {
                JobFailure::retryable(format!("cannot remove {}: {e}", out.display()))
            })?;
        }
        let recipe = self.resolve(p.recipe);
        match generate(&recipe, &out, ctx) {
            Ok(report) => Ok(Generated {
                name: p.name,
                partial: false,
                report: serde_json::to_value(&report).map_err(JobFailure::permanent)?,
            }),
            Err(DatasetError::Cancelled(_)) if out.join("manifest.json").is_file() => {
                // What was written stays and is resumed by the next job with this recipe.
                let stats = stats::of_folder(&out).map_err(dataset_failure)?;
                Ok(Generated {
                    name: p.name,
                    partial: true,
                    report: json!({
                        "objects": stats.objects,
                        "stats": stats,
                    }),
                })
            }
            Err(DatasetError::RecipeMismatch(_)) => Err(JobFailure::permanent(format!(
                "dataset {:?} already holds a dataset made from a different recipe; choose another name, or set \"resume\": false to replace it",
                p.name
            ))),
            Err(e) => Err(dataset_failure(e)),
        }
    }

    async fn commit(
        &self,
        out: Generated,
        cx: &mut CommitContext<'_>,
    ) -> Result<Value, JobFailure> {
        let mut result = json!({
            "dataset": out.name,
            "partial": out.partial || cx.partial,
            "resumable": true,
        });
        if let (Some(result), Some(report)) = (result.as_object_mut(), out.report.as_object()) {
            // Paths on the server are not the client's business: the name identifies it.
            for (key, value) in report.iter().filter(|(k, _)| k.as_str() != "out_dir") {
                result.insert(key.clone(), value.clone());
            }
        }
        Ok(result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_folders_are_one_per_project_id() {
        let data = Path::new("/srv/data");
        assert_eq!(project_dir(data, None).unwrap(), data);
        assert_eq!(
            project_dir(data, Some("7")).unwrap(),
            data.join("projects").join("7")
        );
        for bad in ["", "0", "-1", "07", "+7", "../7", "7/..", "p-even"] {
            assert!(project_dir(data, Some(bad)).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn mesh_sources_stay_out_of_the_servers_own_folders() {
        for own in SERVER_FOLDERS {
            assert!(check_source_path(Path::new(own)).is_err(), "{own}");
            assert!(check_source_path(&Path::new(own).join("x.obj")).is_err());
        }
        for bad in ["/abs/mesh.obj", "../up.obj", "a/../../b", ""] {
            assert!(check_source_path(Path::new(bad)).is_err(), "{bad:?}");
        }
        check_source_path(Path::new("meshes/mug.obj")).unwrap();
        check_source_path(Path::new("my-blobs/x.obj")).unwrap();
    }
}
