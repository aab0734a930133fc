//! Registered benchmark runs (from `benchmark` jobs, `capgrasp bench import` or
//! `POST /dash/benchmark-runs`): list, a run's Table I summary, and the whole run as
//! CSV, one row per object, method, half-angle and sector.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::response::Response;
use axum::routing::get;
use capgrasp_store::dashboards::{self, BenchmarkRun, MetricRow, ObjectBreakdown};
use capgrasp_store::{Page, Role};
use serde::{Deserialize, Serialize};

use super::PageParams;
use crate::app::AppState;
use crate::auth::{Auth, Principal};
use crate::error::ApiResult;
use crate::extract::{ApiPath, ApiQuery};
use crate::pages::download;
use crate::pages::format::{Csv, cell};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/benchmark-runs", get(list))
        .route("/benchmark-runs/{id}", get(get_one))
        .route("/benchmark-runs/{id}/export.csv", get(export_csv))
}

/// The columns of `GET /api/v1/benchmark-runs/{id}/export.csv`, in order.
pub const EXPORT_COLUMNS: [&str; 12] = [
    "run_id",
    "object",
    "method",
    "alpha_deg",
    "sector",
    "grasps",
    "kept",
    "successes",
    "kept_fraction",
    "success_rate",
    "auc",
    "sampling_time_s",
];

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    /// Only this project's runs.
    pub project_id: Option<i64>,
    /// The `next_cursor` of the previous page.
    pub cursor: Option<String>,
    /// Page size, 1-500 (default 50).
    pub limit: Option<i64>,
}

/// Benchmark runs in the caller's projects, newest first.
#[utoipa::path(get, path = "/api/v1/benchmark-runs", tag = "benchmarks", params(ListParams),
    responses((status = 200, body = Page<BenchmarkRun>),
        (status = 404, body = crate::error::Problem, description = "project not visible")))]
pub async fn list(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiQuery(q): ApiQuery<ListParams>,
) -> ApiResult<Json<Page<BenchmarkRun>>> {
    let page = PageParams {
        cursor: q.cursor,
        limit: q.limit,
    }
    .request()?;
    if let Some(p) = q.project_id {
        who.require(&state, p, Role::Viewer, "project").await?;
    }
    Ok(Json(
        dashboards::list_benchmark_runs(&state.db, who.scope(), q.project_id, &page).await?,
    ))
}

/// A run with its Table I (per method and half-angle: AUC, kept ratio, success rate,
/// grasps, sampling time, curve) and its per-object breakdown (Table II).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct BenchmarkRunSummary {
    #[serde(flatten)]
    pub run: BenchmarkRun,
    /// Table I rows, by method then half-angle; the numbers the benchmark aggregated.
    pub table: Vec<MetricRow>,
    /// Successes per object and method over every half-angle and sector.
    pub per_object: Vec<ObjectBreakdown>,
    /// Where the per-sector rows download as CSV.
    pub export_csv: String,
}

async fn visible(state: &AppState, who: &Principal, id: i64) -> ApiResult<BenchmarkRun> {
    let run = dashboards::get_benchmark_run(&state.db, id).await?;
    who.require(state, run.project_id, Role::Viewer, "benchmark run")
        .await?;
    Ok(run)
}

#[utoipa::path(get, path = "/api/v1/benchmark-runs/{id}", tag = "benchmarks",
    params(("id" = i64, Path)),
    responses((status = 200, body = BenchmarkRunSummary),
        (status = 404, body = crate::error::Problem)))]
pub async fn get_one(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<BenchmarkRunSummary>> {
    let run = visible(&state, &who, id).await?;
    let table = dashboards::benchmark_metrics(&state.db, id, None, None).await?;
    let per_object = dashboards::object_breakdown(&state.db, id, None, None, None).await?;
    Ok(Json(BenchmarkRunSummary {
        run,
        table,
        per_object,
        export_csv: format!("/api/v1/benchmark-runs/{id}/export.csv"),
    }))
}

/// The whole run as CSV: one row per object, method, half-angle (degrees) and sector
/// (0-31), ordered that way. Columns: `run_id, object, method, alpha_deg, sector,
/// grasps` (generated), `kept` (approach in the cone), `successes` (simulated),
/// `kept_fraction` = kept / grasps, `success_rate` = successes / grasps (empty without
/// grasps), `auc` (the sector's own success-over-coverage AUC; empty without ground
/// truth), `sampling_time_s` (wall time of the sampling call).
#[utoipa::path(get, path = "/api/v1/benchmark-runs/{id}/export.csv", tag = "benchmarks",
    params(("id" = i64, Path)),
    responses((status = 200, content_type = "text/csv", description = "one row per object, method, alpha and sector"),
        (status = 404, body = crate::error::Problem)))]
pub async fn export_csv(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Response> {
    let run = visible(&state, &who, id).await?;
    let rows = dashboards::benchmark_results(&state.db, id).await?;
    let mut csv = Csv::new(&EXPORT_COLUMNS);
    let ratio = |n: i64, d: i64| (d > 0).then(|| n as f64 / d as f64);
    for r in &rows {
        csv.row([
            run.id.to_string(),
            r.object.clone(),
            r.method.clone(),
            r.alpha_deg.to_string(),
            r.sector.to_string(),
            r.grasps.to_string(),
            r.kept.to_string(),
            r.successes.to_string(),
            cell(ratio(r.kept, r.grasps)),
            cell(ratio(r.successes, r.grasps)),
            cell(r.auc),
            cell(r.sampling_time_s),
        ]);
    }
    Ok(download(
        "text/csv; charset=utf-8",
        &format!("benchmark-{id}.csv"),
        csv.finish(),
    ))
}
