//! Read models of the dashboards (methods comparison, runs, review queue) and the
//! writes only they make: registering a finished benchmark run with its metrics, and a
//! reviewer's agree/disagree vote on one annotation.
//!
//! Every listing pages by keyset (newest first) so pages stay fast with thousands of
//! rows; aggregates run in SQL over indexed columns.

use serde::{Deserialize, Serialize};
use sqlx::FromRow;

use crate::grasp_sets::ReviewState;
use crate::page::{Page, PageRequest};
use crate::{Db, Scope, StoreError};

// ---------------------------------------------------------------------------------
// Benchmark runs
// ---------------------------------------------------------------------------------

/// One method at one half-angle, as the benchmark aggregated it (a cell pair of the
/// paper's Table I plus its curve).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MethodAlphaMetric {
    pub method: String,
    pub alpha_deg: f64,
    /// Area under the success-over-coverage curve (trapezoid rule).
    pub auc: f64,
    /// Fraction of generated grasps whose approach lies in the cone.
    pub kept_ratio: f64,
    pub success_rate: f64,
    pub grasps: i64,
    /// Mean seconds to sample one sector's grasps.
    #[serde(default)]
    pub sampling_time_s: Option<f64>,
    /// `[coverage, success_rate]` points in walk order (best score first).
    #[serde(default)]
    pub curve: Vec<[f64; 2]>,
}

/// One object, method, half-angle and sector of a run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, FromRow, utoipa::ToSchema)]
pub struct SectorResult {
    pub object: String,
    pub method: String,
    pub alpha_deg: f64,
    pub sector: i64,
    pub grasps: i64,
    pub kept: i64,
    pub successes: i64,
    #[serde(default)]
    pub auc: Option<f64>,
    #[serde(default)]
    pub sampling_time_s: Option<f64>,
}

/// A benchmark run to register once it has finished (or was cancelled: `partial`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NewBenchmarkRun {
    pub project_id: i64,
    pub name: String,
    #[serde(default)]
    pub job_id: Option<String>,
    /// Dataset, seed, grasps per sector, weights: whatever reproduces the run.
    #[serde(default)]
    pub config: serde_json::Value,
    #[serde(default)]
    pub duration_s: Option<f64>,
    #[serde(default)]
    pub partial: bool,
    pub metrics: Vec<MethodAlphaMetric>,
    #[serde(default)]
    pub results: Vec<SectorResult>,
}

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct BenchmarkRun {
    pub id: i64,
    pub project_id: i64,
    pub project: String,
    pub name: String,
    pub job_id: Option<String>,
    #[sqlx(json)]
    #[schema(value_type = Object)]
    pub config: serde_json::Value,
    pub duration_s: Option<f64>,
    pub partial: bool,
    pub created_by: Option<i64>,
    pub author: Option<String>,
    pub created_at: String,
    pub methods: i64,
    pub objects: i64,
}

const RUN_SELECT: &str = "SELECT r.id, r.project_id, p.name AS project, r.name, r.job_id, r.config,
        r.duration_s, r.partial, r.created_by, u.username AS author, r.created_at,
        (SELECT COUNT(DISTINCT method) FROM benchmark_metrics m WHERE m.run_id = r.id) AS methods,
        (SELECT COUNT(DISTINCT object) FROM benchmark_results b WHERE b.run_id = r.id) AS objects
    FROM benchmark_runs r
    JOIN projects p ON p.id = r.project_id
    LEFT JOIN users u ON u.id = r.created_by";

#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct MetricRow {
    pub method: String,
    pub alpha_deg: f64,
    pub auc: f64,
    pub kept_ratio: f64,
    pub success_rate: f64,
    pub grasps: i64,
    pub sampling_time_s: Option<f64>,
    #[sqlx(json)]
    pub curve: Vec<[f64; 2]>,
}

/// Table II: one object and method, summed over sectors (and half-angles unless one
/// is chosen).
#[derive(Debug, Clone, Serialize, FromRow, utoipa::ToSchema)]
pub struct ObjectBreakdown {
    pub object: String,
    pub method: String,
    pub grasps: i64,
    pub kept: i64,
    pub successes: i64,
}

fn finite(name: &str, v: f64) -> Result<(), StoreError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(StoreError::Invalid(format!(
            "{name} must be a finite number"
        )))
    }
}

fn fraction(name: &str, v: f64) -> Result<(), StoreError> {
    finite(name, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(StoreError::Invalid(format!(
            "{name} must be between 0 and 1, got {v}"
        )))
    }
}

fn check_run(run: &NewBenchmarkRun) -> Result<(), StoreError> {
    let name = run.name.trim();
    if name.is_empty() || name.len() > 200 {
        return Err(StoreError::Invalid(
            "a benchmark run needs a name of 1-200 characters".into(),
        ));
    }
    crate::text::check("the run's name", crate::TextKind::Name, name)?;
    crate::text::check_json("the run's config", &run.config)?;
    if run.metrics.is_empty() {
        return Err(StoreError::Invalid(
            "a benchmark run needs at least one metric row".into(),
        ));
    }
    if let Some(d) = run.duration_s {
        finite("duration_s", d)?;
    }
    for (i, m) in run.metrics.iter().enumerate() {
        let at = |f: &str| format!("metrics[{i}].{f}");
        if m.method.trim().is_empty() {
            return Err(StoreError::Invalid(format!("metrics[{i}] has no method")));
        }
        if !(m.alpha_deg > 0.0 && m.alpha_deg <= 180.0) {
            return Err(StoreError::Invalid(format!(
                "{} must be in (0, 180] degrees, got {}",
                at("alpha_deg"),
                m.alpha_deg
            )));
        }
        finite(&at("auc"), m.auc)?;
        fraction(&at("kept_ratio"), m.kept_ratio)?;
        fraction(&at("success_rate"), m.success_rate)?;
        if m.grasps < 0 {
            return Err(StoreError::Invalid(format!(
                "{} must not be negative",
                at("grasps")
            )));
        }
        if let Some(t) = m.sampling_time_s {
            finite(&at("sampling_time_s"), t)?;
        }
        if m.curve.iter().flatten().any(|v| !v.is_finite()) {
            return Err(StoreError::Invalid(format!(
                "{} has a non-finite point",
                at("curve")
            )));
        }
    }
    for (i, r) in run.results.iter().enumerate() {
        if r.grasps < 0 || r.kept < 0 || r.successes < 0 || r.sector < 0 {
            return Err(StoreError::Invalid(format!(
                "results[{i}] has a negative count"
            )));
        }
        if r.kept > r.grasps || r.successes > r.grasps {
            return Err(StoreError::Invalid(format!(
                "results[{i}]: kept and successes cannot exceed grasps"
            )));
        }
        if let Some(a) = r.auc {
            finite(&format!("results[{i}].auc"), a)?;
        }
    }
    Ok(())
}

/// Store a finished benchmark run, its Table I metrics and its per-sector rows in one
/// transaction. Returns the run's id.
pub async fn register_benchmark_run(
    db: &Db,
    run: &NewBenchmarkRun,
    created_by: Option<i64>,
) -> Result<i64, StoreError> {
    check_run(run)?;
    let mut tx = crate::begin_immediate(db).await?;
    let id = register_benchmark_run_in(&mut tx, run, created_by).await?;
    tx.commit().await?;
    Ok(id)
}

/// [`register_benchmark_run`] inside a transaction the caller owns (the benchmark job
/// registers its run in the transaction that marks the job finished).
pub async fn register_benchmark_run_in(
    tx: &mut sqlx::SqliteConnection,
    run: &NewBenchmarkRun,
    created_by: Option<i64>,
) -> Result<i64, StoreError> {
    check_run(run)?;
    let config = if run.config.is_null() {
        serde_json::json!({})
    } else {
        run.config.clone()
    };
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO benchmark_runs (project_id, name, job_id, config, duration_s, partial, created_by)
         VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING id",
    )
    .bind(run.project_id)
    .bind(run.name.trim())
    .bind(&run.job_id)
    .bind(config.to_string())
    .bind(run.duration_s)
    .bind(run.partial)
    .bind(created_by)
    .fetch_one(&mut *tx)
    .await?;
    for m in &run.metrics {
        sqlx::query(
            "INSERT INTO benchmark_metrics (run_id, method, alpha_deg, auc, kept_ratio,
                success_rate, grasps, sampling_time_s, curve) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(id)
        .bind(m.method.trim())
        .bind(m.alpha_deg)
        .bind(m.auc)
        .bind(m.kept_ratio)
        .bind(m.success_rate)
        .bind(m.grasps)
        .bind(m.sampling_time_s)
        .bind(serde_json::to_string(&m.curve).unwrap_or_else(|_| "[]".into()))
        .execute(&mut *tx)
        .await
        .map_err(|e| duplicate(e, "two metric rows share a method and half-angle"))?;
    }
    for r in &run.results {
        sqlx::query(
            "INSERT INTO benchmark_results (run_id, object, method, alpha_deg, sector, grasps,
                kept, successes, auc, sampling_time_s) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(id)
        .bind(&r.object)
        .bind(&r.method)
        .bind(r.alpha_deg)
        .bind(r.sector)
        .bind(r.grasps)
        .bind(r.kept)
        .bind(r.successes)
        .bind(r.auc)
        .bind(r.sampling_time_s)
        .execute(&mut *tx)
        .await
        .map_err(|e| {
            duplicate(
                e,
                "two result rows share an object, method, half-angle and sector",
            )
        })?;
    }
    crate::activity::record(
        &mut *tx,
        Some(run.project_id),
        created_by,
        "benchmark_run.created",
        "benchmark_run",
        Some(id),
        serde_json::json!({"name": run.name.trim(), "metrics": run.metrics.len(),
                           "results": run.results.len(), "job_id": run.job_id}),
    )
    .await?;
    Ok(id)
}

fn duplicate(e: sqlx::Error, what: &str) -> StoreError {
    let e = StoreError::from(e);
    if e.is_unique_violation() {
        StoreError::Invalid(what.into())
    } else {
        e
    }
}

pub async fn get_benchmark_run(db: &Db, id: i64) -> Result<BenchmarkRun, StoreError> {
    let sql = format!("{RUN_SELECT} WHERE r.id = ?");
    sqlx::query_as::<_, BenchmarkRun>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("benchmark run"))
}

/// Benchmark runs the scope can see, newest first.
pub async fn list_benchmark_runs(
    db: &Db,
    scope: Scope,
    project_id: Option<i64>,
    page: &PageRequest,
) -> Result<Page<BenchmarkRun>, StoreError> {
    let sql = format!(
        "{RUN_SELECT}
         WHERE r.id < ?1 AND (?2 IS NULL OR r.project_id = ?2)
           AND (?3 IS NULL OR r.project_id IN (SELECT project_id FROM project_members WHERE user_id = ?3))
         ORDER BY r.id DESC LIMIT ?4"
    );
    let rows = sqlx::query_as::<_, BenchmarkRun>(sqlx::AssertSqlSafe(sql))
        .bind(page.before_id())
        .bind(project_id)
        .bind(scope.member_filter())
        .bind(page.fetch())
        .fetch_all(db)
        .await?;
    Ok(Page::from_rows(rows, page, |r| r.id))
}

/// Table I rows of a run, optionally narrowed to one method and/or half-angle.
pub async fn benchmark_metrics(
    db: &Db,
    run_id: i64,
    method: Option<&str>,
    alpha_deg: Option<f64>,
) -> Result<Vec<MetricRow>, StoreError> {
    Ok(sqlx::query_as::<_, MetricRow>(
        "SELECT method, alpha_deg, auc, kept_ratio, success_rate, grasps, sampling_time_s, curve
         FROM benchmark_metrics
         WHERE run_id = ?1 AND (?2 IS NULL OR method = ?2) AND (?3 IS NULL OR alpha_deg = ?3)
         ORDER BY method, alpha_deg",
    )
    .bind(run_id)
    .bind(method)
    .bind(alpha_deg)
    .fetch_all(db)
    .await?)
}

/// Table II of a run: successes per object and method.
pub async fn object_breakdown(
    db: &Db,
    run_id: i64,
    object: Option<&str>,
    method: Option<&str>,
    alpha_deg: Option<f64>,
) -> Result<Vec<ObjectBreakdown>, StoreError> {
    Ok(sqlx::query_as::<_, ObjectBreakdown>(
        "SELECT object, method, SUM(grasps) AS grasps, SUM(kept) AS kept,
                SUM(successes) AS successes
         FROM benchmark_results
         WHERE run_id = ?1 AND (?2 IS NULL OR object = ?2) AND (?3 IS NULL OR method = ?3)
           AND (?4 IS NULL OR alpha_deg = ?4)
         GROUP BY object, method ORDER BY object, method",
    )
    .bind(run_id)
    .bind(object)
    .bind(method)
    .bind(alpha_deg)
    .fetch_all(db)
    .await?)
}

/// Every per-sector row of a run, ordered by object, method, half-angle and sector
/// (the whole-benchmark CSV export).
pub async fn benchmark_results(db: &Db, run_id: i64) -> Result<Vec<SectorResult>, StoreError> {
    Ok(sqlx::query_as::<_, SectorResult>(
        "SELECT object, method, alpha_deg, sector, grasps, kept, successes, auc, sampling_time_s
         FROM benchmark_results WHERE run_id = ?
         ORDER BY object, method, alpha_deg, sector",
    )
    .bind(run_id)
    .fetch_all(db)
    .await?)
}

/// The runs a job registered (normally one), newest first.
pub async fn benchmark_runs_of_job(db: &Db, job_id: &str) -> Result<Vec<BenchmarkRun>, StoreError> {
    let sql = format!("{RUN_SELECT} WHERE r.job_id = ? ORDER BY r.id DESC");
    Ok(sqlx::query_as::<_, BenchmarkRun>(sqlx::AssertSqlSafe(sql))
        .bind(job_id)
        .fetch_all(db)
        .await?)
}

/// The object names of a run (for the filter's choices).
pub async fn run_objects(db: &Db, run_id: i64) -> Result<Vec<String>, StoreError> {
    Ok(sqlx::query_scalar(
        "SELECT DISTINCT object FROM benchmark_results WHERE run_id = ? ORDER BY object",
    )
    .bind(run_id)
    .fetch_all(db)
    .await?)
}

// ---------------------------------------------------------------------------------
// Grasp sets as a comparison source
// ---------------------------------------------------------------------------------

/// What to aggregate over when the methods dashboard reads stored grasp sets.
#[derive(Debug, Clone, Default)]
pub struct SetMetricFilter {
    pub project_id: Option<i64>,
    pub object_id: Option<i64>,
    pub method: Option<String>,
    pub alpha_deg: Option<f64>,
}

/// Grasp sets of one method at one half-angle of the cone they were sampled for
/// (NULL: sets made without a cone).
#[derive(Debug, Clone, Serialize, FromRow)]
pub struct SetMetric {
    pub method: String,
    pub alpha_deg: Option<f64>,
    pub sets: i64,
    pub grasps: i64,
    /// Grasps with a known in-cone flag.
    pub with_cone: i64,
    /// Stored grasps inside their set's cone.
    pub kept: i64,
    /// The mean over the sets of each set's kept ratio: the one its method reported
    /// (`params.kept_ratio`: a filter baseline's grasps kept of those sampled), else the
    /// fraction of its stored grasps inside its cone.
    pub kept_ratio: Option<f64>,
    /// Grasps with a simulated outcome.
    pub evaluated: i64,
    pub successes: i64,
    pub mean_score: Option<f64>,
    /// Mean seconds of the jobs that produced the sets (when they came from jobs).
    pub mean_job_s: Option<f64>,
}

impl SetMetric {
    pub fn success_rate(&self) -> Option<f64> {
        (self.evaluated > 0).then(|| self.successes as f64 / self.evaluated as f64)
    }
}

/// Kept ratio, success rate, score and job time per method and half-angle over the
/// grasp sets the scope can see.
pub async fn grasp_set_metrics(
    db: &Db,
    scope: Scope,
    filter: &SetMetricFilter,
) -> Result<Vec<SetMetric>, StoreError> {
    let sql = String::from(
        "WITH sets AS (
            SELECT s.id, s.method, s.cone_half_angle_deg AS alpha_deg,
                   (SELECT (j.finished_at - j.started_at) / 1000.0 FROM jobs j
                     WHERE j.id = s.job_id AND j.finished_at IS NOT NULL) AS job_s,
                   COALESCE(CASE WHEN json_type(s.params, '$.kept_ratio') IN ('real', 'integer') THEN json_extract(s.params, '$.kept_ratio') END,
                            (SELECT AVG(in_cone) FROM grasps WHERE grasp_set_id = s.id)) AS kept_ratio
            FROM grasp_sets s
            WHERE (?1 IS NULL OR s.project_id = ?1) AND (?2 IS NULL OR s.object_id = ?2)
              AND (?3 IS NULL OR s.method = ?3) AND (?4 IS NULL OR s.cone_half_angle_deg = ?4)
              AND (?5 IS NULL OR s.project_id IN
                   (SELECT project_id FROM project_members WHERE user_id = ?5))
         )
         SELECT sets.method, sets.alpha_deg, COUNT(DISTINCT sets.id) AS sets,
                COUNT(g.id) AS grasps,
                COUNT(g.in_cone) AS with_cone,
                COALESCE(SUM(g.in_cone), 0) AS kept,
                (SELECT AVG(s2.kept_ratio) FROM sets s2 WHERE s2.method = sets.method
                   AND s2.alpha_deg IS sets.alpha_deg) AS kept_ratio,
                COUNT(json_extract(g.sim_outcome, '$.success')) AS evaluated,
                COALESCE(SUM(json_extract(g.sim_outcome, '$.success') = 1), 0) AS successes,
                AVG(g.score) AS mean_score,
                (SELECT AVG(s2.job_s) FROM sets s2 WHERE s2.method = sets.method
                   AND s2.alpha_deg IS sets.alpha_deg) AS mean_job_s
         FROM sets LEFT JOIN grasps g ON g.grasp_set_id = sets.id
         GROUP BY sets.method, sets.alpha_deg
         ORDER BY sets.method, sets.alpha_deg",
    );
    Ok(sqlx::query_as::<_, SetMetric>(sqlx::AssertSqlSafe(sql))
        .bind(filter.project_id)
        .bind(filter.object_id)
        .bind(&filter.method)
        .bind(filter.alpha_deg)
        .bind(scope.member_filter())
        .fetch_all(db)
        .await?)
}

// ---------------------------------------------------------------------------------
// Runs: jobs and grasp sets with who, when, config and duration
// ---------------------------------------------------------------------------------

/// A job as the runs page lists it. Times are Unix milliseconds (the queue's clock).
#[derive(Debug, Clone, Serialize, FromRow)]
pub struct JobRun {
    pub id: String,
    pub kind: String,
    pub status: String,
    pub payload: String,
    pub result: Option<String>,
    pub progress: f64,
    pub attempts: i64,
    pub last_error: Option<String>,
    pub project_id: Option<i64>,
    pub project: Option<String>,
    pub author: Option<String>,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
}

impl JobRun {
    /// Seconds from the latest attempt's start to its end.
    pub fn duration_s(&self) -> Option<f64> {
        Some((self.finished_at? - self.started_at?) as f64 / 1000.0)
    }
}

/// One page of jobs, newest first; the cursor is the last job id of the previous page
/// (ids are UUID v7, time ordered).
#[derive(Debug, Clone, Serialize)]
pub struct JobPage {
    pub items: Vec<JobRun>,
    pub next_cursor: Option<String>,
}

const JOB_SELECT: &str =
    "SELECT j.id, j.kind, j.status, j.payload, j.result, j.progress, j.attempts,
        j.last_error, CAST(j.project_id AS INTEGER) AS project_id, p.name AS project,
        u.username AS author, j.created_at, j.started_at, j.finished_at
    FROM jobs j
    LEFT JOIN projects p ON p.id = CAST(j.project_id AS INTEGER)
    LEFT JOIN users u ON u.id = CAST(j.created_by AS INTEGER)";

pub async fn list_jobs(
    db: &Db,
    scope: Scope,
    project_id: Option<i64>,
    kind: Option<&str>,
    before: Option<&str>,
    limit: i64,
) -> Result<JobPage, StoreError> {
    let sql = format!(
        "{JOB_SELECT}
         WHERE (?1 IS NULL OR j.id < ?1)
           AND (?2 IS NULL OR j.project_id = CAST(?2 AS TEXT))
           AND (?3 IS NULL OR j.kind = ?3)
           AND (?4 IS NULL OR j.project_id IN
                (SELECT CAST(project_id AS TEXT) FROM project_members WHERE user_id = ?4))
         ORDER BY j.id DESC LIMIT ?5"
    );
    let mut items = sqlx::query_as::<_, JobRun>(sqlx::AssertSqlSafe(sql))
        .bind(before)
        .bind(project_id)
        .bind(kind)
        .bind(scope.member_filter())
        .bind(limit + 1)
        .fetch_all(db)
        .await?;
    let more = items.len() as i64 > limit;
    items.truncate(limit.max(0) as usize);
    let next_cursor = if more {
        items.last().map(|j| j.id.clone())
    } else {
        None
    };
    Ok(JobPage { items, next_cursor })
}

pub async fn get_job(db: &Db, id: &str) -> Result<JobRun, StoreError> {
    let sql = format!("{JOB_SELECT} WHERE j.id = ?");
    sqlx::query_as::<_, JobRun>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("job"))
}

/// A grasp set with what the runs page and the side-by-side comparison show.
#[derive(Debug, Clone, Serialize, FromRow)]
pub struct SetRun {
    pub id: i64,
    pub project_id: i64,
    pub project: String,
    pub object_id: i64,
    pub object: String,
    pub name: String,
    pub method: String,
    pub params: String,
    pub job_id: Option<String>,
    pub partial: bool,
    pub grasp_count: i64,
    pub review_state: ReviewState,
    pub review_reason: Option<String>,
    pub author: Option<String>,
    pub created_at: String,
    /// The half-angle of the cone the set was sampled for.
    pub alpha_deg: Option<f64>,
    pub job_s: Option<f64>,
    pub with_cone: i64,
    pub kept: i64,
    /// The kept ratio its method reported (`params.kept_ratio`), when it did.
    pub method_kept_ratio: Option<f64>,
    pub evaluated: i64,
    pub successes: i64,
    /// Mean raw score, on the method's own scale (not comparable across methods).
    pub mean_score: Option<f64>,
    /// Success rate of the best-ranked tenth of the set's evaluated grasps (at least
    /// one), ranked by the set's own scores: comparable across methods.
    pub top_success: Option<f64>,
    pub annotations: i64,
}

impl SetRun {
    /// The method's own kept ratio (a filter baseline: grasps kept of those sampled),
    /// else the fraction of the stored grasps inside the set's cone.
    pub fn kept_ratio(&self) -> Option<f64> {
        self.method_kept_ratio
            .or_else(|| (self.with_cone > 0).then(|| self.kept as f64 / self.with_cone as f64))
    }
    pub fn success_rate(&self) -> Option<f64> {
        (self.evaluated > 0).then(|| self.successes as f64 / self.evaluated as f64)
    }
}

const SET_SELECT: &str =
    "SELECT s.id, s.project_id, p.name AS project, s.object_id, o.name AS object,
        s.name, s.method, s.params, s.job_id, s.partial, s.grasp_count, s.review_state,
        s.review_reason, u.username AS author, s.created_at, s.cone_half_angle_deg AS alpha_deg,
        (SELECT (j.finished_at - j.started_at) / 1000.0 FROM jobs j
          WHERE j.id = s.job_id AND j.finished_at IS NOT NULL) AS job_s,
        (SELECT COUNT(in_cone) FROM grasps WHERE grasp_set_id = s.id) AS with_cone,
        (SELECT COALESCE(SUM(in_cone), 0) FROM grasps WHERE grasp_set_id = s.id) AS kept,
        CASE WHEN json_type(s.params, '$.kept_ratio') IN ('real', 'integer') THEN json_extract(s.params, '$.kept_ratio') END AS method_kept_ratio,
        (SELECT COUNT(json_extract(sim_outcome, '$.success')) FROM grasps
          WHERE grasp_set_id = s.id) AS evaluated,
        (SELECT COALESCE(SUM(json_extract(sim_outcome, '$.success') = 1), 0) FROM grasps
          WHERE grasp_set_id = s.id) AS successes,
        (SELECT AVG(score) FROM grasps WHERE grasp_set_id = s.id) AS mean_score,
        (SELECT AVG(ok) FROM (
            SELECT COALESCE(json_extract(sim_outcome, '$.success') = 1, 0) AS ok,
                   ROW_NUMBER() OVER (ORDER BY score DESC NULLS LAST, idx) AS place,
                   COUNT(*) OVER () AS evaluated
            FROM grasps WHERE grasp_set_id = s.id
              AND json_extract(sim_outcome, '$.success') IS NOT NULL)
          WHERE place <= MAX(1, (evaluated + 9) / 10)) AS top_success,
        (SELECT COUNT(*) FROM annotations a JOIN grasps g ON g.id = a.grasp_id
          WHERE g.grasp_set_id = s.id) AS annotations
    FROM grasp_sets s
    JOIN projects p ON p.id = s.project_id
    JOIN objects o ON o.id = s.object_id
    LEFT JOIN users u ON u.id = s.created_by";

#[derive(Debug, Clone, Default)]
pub struct SetRunFilter {
    pub project_id: Option<i64>,
    pub object_id: Option<i64>,
    pub method: Option<String>,
    pub review_state: Option<ReviewState>,
}

/// Grasp sets the scope can see, newest first.
pub async fn list_set_runs(
    db: &Db,
    scope: Scope,
    filter: &SetRunFilter,
    page: &PageRequest,
) -> Result<Page<SetRun>, StoreError> {
    let sql = format!(
        "{SET_SELECT}
         WHERE s.id < ?1 AND (?2 IS NULL OR s.project_id = ?2) AND (?3 IS NULL OR s.object_id = ?3)
           AND (?4 IS NULL OR s.method = ?4) AND (?5 IS NULL OR s.review_state = ?5)
           AND (?6 IS NULL OR s.project_id IN (SELECT project_id FROM project_members WHERE user_id = ?6))
         ORDER BY s.id DESC LIMIT ?7"
    );
    let rows = sqlx::query_as::<_, SetRun>(sqlx::AssertSqlSafe(sql))
        .bind(page.before_id())
        .bind(filter.project_id)
        .bind(filter.object_id)
        .bind(&filter.method)
        .bind(filter.review_state)
        .bind(scope.member_filter())
        .bind(page.fetch())
        .fetch_all(db)
        .await?;
    Ok(Page::from_rows(rows, page, |r| r.id))
}

pub async fn get_set_run(db: &Db, id: i64) -> Result<SetRun, StoreError> {
    let sql = format!("{SET_SELECT} WHERE s.id = ?");
    sqlx::query_as::<_, SetRun>(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or(StoreError::NotFound("grasp set"))
}

/// Cumulative success rate of a set's evaluated grasps walked from the best score down:
/// `[fraction of evaluated grasps taken, success rate so far]`.
pub async fn set_success_curve(db: &Db, id: i64) -> Result<Vec<[f64; 2]>, StoreError> {
    let outcomes: Vec<(i64,)> = sqlx::query_as(
        "SELECT COALESCE(json_extract(sim_outcome, '$.success') = 1, 0) FROM grasps
         WHERE grasp_set_id = ? AND json_extract(sim_outcome, '$.success') IS NOT NULL
         ORDER BY score DESC NULLS LAST, idx",
    )
    .bind(id)
    .fetch_all(db)
    .await?;
    let n = outcomes.len() as f64;
    let mut ok = 0.0;
    Ok(outcomes
        .iter()
        .enumerate()
        .map(|(i, (s,))| {
            ok += *s as f64;
            [(i + 1) as f64 / n, ok / (i + 1) as f64]
        })
        .collect())
}

/// The distinct objects of the sets a scope can see in a project (filter choices).
pub async fn set_objects(
    db: &Db,
    scope: Scope,
    project_id: Option<i64>,
) -> Result<Vec<(i64, String)>, StoreError> {
    let sql = String::from(
        "SELECT DISTINCT o.id, o.name FROM grasp_sets s JOIN objects o ON o.id = s.object_id
         WHERE (?1 IS NULL OR s.project_id = ?1) AND (?2 IS NULL OR s.project_id IN
                (SELECT project_id FROM project_members WHERE user_id = ?2))
         ORDER BY o.name LIMIT 500",
    );
    Ok(sqlx::query_as(sqlx::AssertSqlSafe(sql))
        .bind(project_id)
        .bind(scope.member_filter())
        .fetch_all(db)
        .await?)
}

// ---------------------------------------------------------------------------------
// Review
// ---------------------------------------------------------------------------------

/// An annotation with its author and the reviewers' votes on it.
#[derive(Debug, Clone, Serialize, FromRow)]
pub struct AnnotationWithVotes {
    pub id: i64,
    pub grasp_id: i64,
    pub grasp_idx: i64,
    pub label: String,
    pub comment: String,
    pub author: Option<String>,
    pub created_at: String,
    pub agree: i64,
    pub disagree: i64,
    /// The viewing user's own vote, if any.
    pub my_vote: Option<String>,
}

/// A set's annotations, grouped by author (author, then newest first), a page at a time.
pub async fn annotations_with_votes(
    db: &Db,
    grasp_set_id: i64,
    viewer_id: i64,
    author: Option<&str>,
    page: &PageRequest,
) -> Result<Page<AnnotationWithVotes>, StoreError> {
    let rows = sqlx::query_as::<_, AnnotationWithVotes>(
        "SELECT a.id, a.grasp_id, g.idx AS grasp_idx, a.label, a.comment, u.username AS author,
                a.created_at,
                (SELECT COUNT(*) FROM annotation_votes v WHERE v.annotation_id = a.id
                   AND v.verdict = 'agree') AS agree,
                (SELECT COUNT(*) FROM annotation_votes v WHERE v.annotation_id = a.id
                   AND v.verdict = 'disagree') AS disagree,
                (SELECT verdict FROM annotation_votes v WHERE v.annotation_id = a.id
                   AND v.user_id = ?2) AS my_vote
         FROM annotations a
         JOIN grasps g ON g.id = a.grasp_id
         LEFT JOIN users u ON u.id = a.author_id
         WHERE g.grasp_set_id = ?1 AND a.id < ?3 AND (?4 IS NULL OR u.username = ?4)
         ORDER BY a.id DESC LIMIT ?5",
    )
    .bind(grasp_set_id)
    .bind(viewer_id)
    .bind(page.before_id())
    .bind(author)
    .bind(page.fetch())
    .fetch_all(db)
    .await?;
    Ok(Page::from_rows(rows, page, |a| a.id))
}

/// Label counts per author on a set: (author, good, bad, unsure).
pub async fn annotation_authors(
    db: &Db,
    grasp_set_id: i64,
) -> Result<Vec<(Option<String>, i64, i64, i64)>, StoreError> {
    Ok(sqlx::query_as(
        "SELECT u.username, SUM(a.label = 'good'), SUM(a.label = 'bad'), SUM(a.label = 'unsure')
         FROM annotations a JOIN grasps g ON g.id = a.grasp_id
         LEFT JOIN users u ON u.id = a.author_id
         WHERE g.grasp_set_id = ? GROUP BY u.username ORDER BY u.username",
    )
    .bind(grasp_set_id)
    .fetch_all(db)
    .await?)
}

/// The grasp set an annotation belongs to, and that set's project.
pub async fn annotation_set(db: &Db, annotation_id: i64) -> Result<(i64, i64), StoreError> {
    sqlx::query_as(
        "SELECT s.id, s.project_id FROM annotations a JOIN grasps g ON g.id = a.grasp_id
         JOIN grasp_sets s ON s.id = g.grasp_set_id WHERE a.id = ?",
    )
    .bind(annotation_id)
    .fetch_optional(db)
    .await?
    .ok_or(StoreError::NotFound("annotation"))
}

/// A reviewer agrees or disagrees with an annotation (a later vote replaces theirs).
pub async fn vote(
    db: &Db,
    annotation_id: i64,
    user_id: i64,
    agree: bool,
) -> Result<(), StoreError> {
    let verdict = if agree { "agree" } else { "disagree" };
    let mut tx = crate::begin_immediate(db).await?;
    let (set_id, project_id): (i64, i64) = sqlx::query_as(
        "SELECT s.id, s.project_id FROM annotations a JOIN grasps g ON g.id = a.grasp_id
         JOIN grasp_sets s ON s.id = g.grasp_set_id WHERE a.id = ?",
    )
    .bind(annotation_id)
    .fetch_optional(&mut *tx)
    .await?
    .ok_or(StoreError::NotFound("annotation"))?;
    sqlx::query(
        "INSERT INTO annotation_votes (annotation_id, user_id, verdict) VALUES (?, ?, ?)
         ON CONFLICT (annotation_id, user_id) DO UPDATE SET verdict = excluded.verdict,
            created_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')",
    )
    .bind(annotation_id)
    .bind(user_id)
    .bind(verdict)
    .execute(&mut *tx)
    .await?;
    crate::activity::record(
        &mut tx,
        Some(project_id),
        Some(user_id),
        "annotation.voted",
        "grasp_set",
        Some(set_id),
        serde_json::json!({"annotation_id": annotation_id, "verdict": verdict}),
    )
    .await?;
    tx.commit().await?;
    Ok(())
}

/// Sets per review state in a project: (state, count).
pub async fn review_counts(
    db: &Db,
    project_id: i64,
) -> Result<Vec<(ReviewState, i64)>, StoreError> {
    Ok(sqlx::query_as(
        "SELECT review_state, COUNT(*) FROM grasp_sets WHERE project_id = ?
         GROUP BY review_state",
    )
    .bind(project_id)
    .fetch_all(db)
    .await?)
}

/// The projects a scope can see, by name: (id, name).
pub async fn visible_projects(db: &Db, scope: Scope) -> Result<Vec<(i64, String)>, StoreError> {
    Ok(sqlx::query_as(
        "SELECT id, name FROM projects
         WHERE ?1 IS NULL OR id IN (SELECT project_id FROM project_members WHERE user_id = ?1)
         ORDER BY name",
    )
    .bind(scope.member_filter())
    .fetch_all(db)
    .await?)
}

/// Read a benchmark results folder as the benchmark runner writes it (`summary.json`
/// with the run report and its Table I / curves, `objects/<object>.jsonl` with one unit
/// per line) into a run to register. The field names are the runner's JSON, so this
/// crate does not depend on the runner. Table I rows without an AUC (no ground truth)
/// are left out.
pub fn run_from_results_folder(
    dir: &std::path::Path,
    project_id: i64,
    name: &str,
) -> Result<NewBenchmarkRun, StoreError> {
    use serde_json::Value;
    let invalid = |what: String| StoreError::Invalid(format!("{}: {what}", dir.display()));
    let summary_path = dir.join("summary.json");
    let report: Value = serde_json::from_slice(&std::fs::read(&summary_path)?)
        .map_err(|e| invalid(format!("summary.json is not JSON: {e}")))?;
    let f64_of = |v: &Value, k: &str| v.get(k).and_then(Value::as_f64);
    let str_of = |v: &Value, k: &str| v.get(k).and_then(Value::as_str).map(str::to_string);
    let summary = report.get("summary").unwrap_or(&Value::Null);
    let curves = summary
        .get("curves")
        .and_then(Value::as_array)
        .cloned()
        .unwrap_or_default();
    let mut metrics = Vec::new();
    for row in summary
        .get("table")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        let (Some(method), Some(alpha), Some(auc)) = (
            str_of(row, "method"),
            f64_of(row, "alpha_deg"),
            f64_of(row, "auc"),
        ) else {
            continue;
        };
        let curve = curves
            .iter()
            .find(|c| {
                str_of(c, "method").as_deref() == Some(method.as_str())
                    && f64_of(c, "alpha_deg") == Some(alpha)
            })
            .and_then(|c| c.get("points").and_then(Value::as_array))
            .map(|pts| {
                pts.iter()
                    .filter_map(|p| Some([f64_of(p, "coverage")?, f64_of(p, "success_rate")?]))
                    .collect()
            })
            .unwrap_or_default();
        metrics.push(MethodAlphaMetric {
            method,
            alpha_deg: alpha,
            auc,
            kept_ratio: f64_of(row, "kept_ratio").unwrap_or(0.0),
            success_rate: f64_of(row, "success_rate").unwrap_or(0.0),
            grasps: row.get("grasps").and_then(Value::as_i64).unwrap_or(0),
            sampling_time_s: f64_of(row, "sample_ms").map(|ms| ms / 1000.0),
            curve,
        });
    }
    let mut results = Vec::new();
    let objects_dir = dir.join("objects");
    if objects_dir.is_dir() {
        let mut files: Vec<_> = std::fs::read_dir(&objects_dir)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
            .collect();
        files.sort();
        for file in files {
            let text = std::fs::read_to_string(&file)?;
            for (i, line) in text
                .lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty())
            {
                let unit: Value = serde_json::from_str(line)
                    .map_err(|e| invalid(format!("{} line {}: {e}", file.display(), i + 1)))?;
                let count = |k: &str| unit.get(k).and_then(Value::as_i64).unwrap_or(0);
                let kept = unit
                    .get("outcomes")
                    .and_then(Value::as_array)
                    .map(|o| {
                        o.iter()
                            .filter(|g| g.get("in_cone") == Some(&Value::Bool(true)))
                            .count() as i64
                    })
                    .unwrap_or(0);
                results.push(SectorResult {
                    object: str_of(&unit, "object").ok_or_else(|| {
                        invalid(format!("{} line {} has no object", file.display(), i + 1))
                    })?,
                    method: str_of(&unit, "method").unwrap_or_default(),
                    alpha_deg: f64_of(&unit, "alpha_deg").unwrap_or(0.0),
                    sector: count("sector"),
                    grasps: count("grasps"),
                    kept,
                    successes: count("successes"),
                    auc: f64_of(&unit, "auc"),
                    sampling_time_s: f64_of(&unit, "sample_ms").map(|ms| ms / 1000.0),
                });
            }
        }
    }
    let units_total = report
        .get("units_total")
        .and_then(Value::as_u64)
        .unwrap_or(0) as usize;
    Ok(NewBenchmarkRun {
        project_id,
        name: name.to_string(),
        job_id: None,
        config: serde_json::json!({
            "config": report.get("config").cloned().unwrap_or(Value::Null),
            "objects": report.get("objects").cloned().unwrap_or(Value::Null),
            "folder": dir.display().to_string(),
        }),
        duration_s: f64_of(&report, "elapsed_s"),
        partial: units_total > 0 && results.len() < units_total,
        metrics,
        results,
    })
}
