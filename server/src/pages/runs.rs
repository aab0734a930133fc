//! The runs page: jobs, grasp sets and benchmark runs with who ran what, when, with
//! which weights and config, and how long it took; and two runs side by side.

use askama::Template;
use askama_web::WebTemplate;
use axum::extract::{Query, State};
use axum::response::Response;
use capgrasp_store::Role;
use capgrasp_store::dashboards::{self, JobRun, SetRun, SetRunFilter};
use serde::Deserialize;

use super::export;
use super::format::{self, Csv, cell, degrees, opt_num3, opt_pct, query};
use super::plots::{self, Chart, ChartKind, Series};
use super::{
    Nav, PageError, PageResult, PageUser, checked_project, download, opt_i64, opt_str, page_request,
};
use crate::app::AppState;
use crate::auth::Principal;
use crate::error::ApiError;

const PAGE_SIZE: i64 = 25;

#[derive(Debug, Clone, Default, Deserialize)]
pub struct RunsQuery {
    pub project: Option<String>,
    /// Job kind filter (sample, evaluate, benchmark, ...).
    pub kind: Option<String>,
    /// Grasp-set method filter.
    pub method: Option<String>,
    pub jobs_cursor: Option<String>,
    pub sets_cursor: Option<String>,
    pub bench_cursor: Option<String>,
    pub limit: Option<String>,
}

pub struct JobView {
    pub id: String,
    pub short_id: String,
    pub kind: String,
    pub status: String,
    pub project: String,
    pub author: String,
    pub created: String,
    pub duration: String,
    pub weights: String,
    pub config: String,
    pub error: String,
}

fn short(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        format!("{}…", s.chars().take(n).collect::<String>())
    }
}

/// The weights a job used, when its payload names them.
fn weights_of(payload: &serde_json::Value) -> Option<String> {
    ["weights", "checkpoint", "model", "weights_path"]
        .iter()
        .find_map(|k| payload.get(*k).filter(|v| !v.is_null()))
        .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_string))
}

impl From<&JobRun> for JobView {
    fn from(j: &JobRun) -> Self {
        let payload: serde_json::Value = serde_json::from_str(&j.payload).unwrap_or_default();
        Self {
            id: j.id.clone(),
            short_id: short(&j.id, 13),
            kind: j.kind.clone(),
            status: j.status.clone(),
            project: j.project.clone().unwrap_or_else(|| "–".into()),
            author: j.author.clone().unwrap_or_else(|| "–".into()),
            created: format::epoch_ms(j.created_at),
            duration: format::duration(j.duration_s()),
            weights: weights_of(&payload).unwrap_or_else(|| "default".into()),
            config: short(&j.payload, 160),
            error: j
                .last_error
                .clone()
                .map(|e| short(&e, 120))
                .unwrap_or_default(),
        }
    }
}

pub struct SetView {
    pub id: i64,
    pub object_id: i64,
    pub project: String,
    pub object: String,
    pub method: String,
    pub alpha: String,
    pub author: String,
    pub created: String,
    pub job: String,
    pub duration: String,
    pub grasps: i64,
    pub kept: String,
    pub success: String,
    pub top_success: String,
    pub score: String,
    pub state: String,
    pub params: String,
    pub weights: String,
}

impl From<&SetRun> for SetView {
    fn from(s: &SetRun) -> Self {
        let params: serde_json::Value = serde_json::from_str(&s.params).unwrap_or_default();
        Self {
            id: s.id,
            object_id: s.object_id,
            project: s.project.clone(),
            object: s.object.clone(),
            method: s.method.clone(),
            alpha: s.alpha_deg.map_or_else(|| "–".into(), degrees),
            author: s.author.clone().unwrap_or_else(|| "–".into()),
            created: format::stamp(&s.created_at),
            job: s
                .job_id
                .as_deref()
                .map(|j| short(j, 13))
                .unwrap_or_else(|| "–".into()),
            duration: format::duration(s.job_s),
            grasps: s.grasp_count,
            kept: opt_pct(s.kept_ratio()),
            success: opt_pct(s.success_rate()),
            top_success: opt_pct(s.top_success),
            score: opt_num3(s.mean_score),
            state: review_state_name(s.review_state).into(),
            params: short(&format::human_json(&params), 160),
            weights: weights_of(&params).unwrap_or_else(|| "default".into()),
        }
    }
}

pub fn review_state_name(s: capgrasp_store::grasp_sets::ReviewState) -> &'static str {
    use capgrasp_store::grasp_sets::ReviewState::*;
    match s {
        Unreviewed => "unreviewed",
        InReview => "in_review",
        Accepted => "accepted",
        Rejected => "rejected",
    }
}

pub struct BenchView {
    pub id: i64,
    pub name: String,
    pub project: String,
    pub author: String,
    pub created: String,
    pub duration: String,
    pub methods: i64,
    pub objects: i64,
    pub config: String,
    /// The benchmark job that produced it (`–` for imported runs).
    pub job: String,
    pub job_id: String,
    pub partial: bool,
    /// The whole run, one row per object, method, half-angle and sector.
    pub export_csv: String,
}

impl From<&dashboards::BenchmarkRun> for BenchView {
    fn from(r: &dashboards::BenchmarkRun) -> Self {
        Self {
            id: r.id,
            name: r.name.clone(),
            project: r.project.clone(),
            author: r.author.clone().unwrap_or_else(|| "–".into()),
            created: format::stamp(&r.created_at),
            duration: format::duration(r.duration_s),
            methods: r.methods,
            objects: r.objects,
            config: short(&r.config.to_string(), 160),
            job: r
                .job_id
                .as_deref()
                .map(|j| short(j, 13))
                .unwrap_or_else(|| "–".into()),
            job_id: r.job_id.clone().unwrap_or_default(),
            partial: r.partial,
            export_csv: format!("/api/v1/benchmark-runs/{}/export.csv", r.id),
        }
    }
}

#[derive(Template, WebTemplate)]
#[template(path = "dash/runs.html")]
pub struct RunsPage {
    nav: Nav,
    project: String,
    kind: String,
    method: String,
    jobs: Vec<JobView>,
    sets: Vec<SetView>,
    bench: Vec<BenchView>,
    jobs_next: Option<String>,
    sets_next: Option<String>,
    bench_next: Option<String>,
    first_page: String,
    jobs_csv: String,
    sets_csv: String,
    bench_csv: String,
}

struct RunsFilters {
    project: Option<i64>,
    kind: Option<String>,
    method: Option<String>,
}

async fn filters(state: &AppState, who: &Principal, q: &RunsQuery) -> PageResult<RunsFilters> {
    Ok(RunsFilters {
        project: checked_project(state, who, opt_i64("project", &q.project)?).await?,
        kind: opt_str(&q.kind),
        method: opt_str(&q.method),
    })
}

fn base_pairs(f: &RunsFilters) -> Vec<(&'static str, Option<String>)> {
    vec![
        ("project", f.project.map(|p| p.to_string())),
        ("kind", f.kind.clone()),
        ("method", f.method.clone()),
    ]
}

pub async fn page(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<RunsQuery>,
) -> PageResult<RunsPage> {
    let f = filters(&state, &who, &q).await?;
    let limit = opt_i64("limit", &q.limit)?.unwrap_or(PAGE_SIZE);
    if !(1..=500).contains(&limit) {
        return Err(PageError(ApiError::bad_request(
            "limit must be between 1 and 500",
        )));
    }
    let jobs = dashboards::list_jobs(
        &state.db,
        who.scope(),
        f.project,
        f.kind.as_deref(),
        opt_str(&q.jobs_cursor).as_deref(),
        limit,
    )
    .await?;
    let set_page = page_request(&q.sets_cursor, &q.limit, PAGE_SIZE)?;
    let set_filter = SetRunFilter {
        project_id: f.project,
        method: f.method.clone(),
        ..SetRunFilter::default()
    };
    let sets = dashboards::list_set_runs(&state.db, who.scope(), &set_filter, &set_page).await?;
    let bench_page = page_request(&q.bench_cursor, &q.limit, PAGE_SIZE)?;
    let bench =
        dashboards::list_benchmark_runs(&state.db, who.scope(), f.project, &bench_page).await?;
    let link = |key: &'static str, cursor: Option<String>| {
        cursor.map(|c| {
            let mut pairs = base_pairs(&f);
            pairs.push(("limit", q.limit.clone()));
            // Keep the other lists where they are.
            for (k, v) in [
                ("jobs_cursor", &q.jobs_cursor),
                ("sets_cursor", &q.sets_cursor),
                ("bench_cursor", &q.bench_cursor),
            ] {
                pairs.push((k, if k == key { Some(c.clone()) } else { v.clone() }));
            }
            format!("/dash/runs?{}", query(&pairs))
        })
    };
    let nav = Nav::new(&state, &who, "runs").await?;
    Ok(RunsPage {
        project: f.project.map(|p| p.to_string()).unwrap_or_default(),
        kind: f.kind.clone().unwrap_or_default(),
        method: f.method.clone().unwrap_or_default(),
        jobs: jobs.items.iter().map(JobView::from).collect(),
        sets: sets.items.iter().map(SetView::from).collect(),
        bench: bench.items.iter().map(BenchView::from).collect(),
        jobs_next: link("jobs_cursor", jobs.next_cursor),
        sets_next: link("sets_cursor", sets.next_cursor),
        bench_next: link("bench_cursor", bench.next_cursor),
        first_page: format!("/dash/runs?{}", query(&base_pairs(&f))),
        jobs_csv: format!("/dash/runs/jobs.csv?{}", query(&base_pairs(&f))),
        sets_csv: format!("/dash/runs/sets.csv?{}", query(&base_pairs(&f))),
        bench_csv: format!("/dash/runs/benchmarks.csv?{}", query(&base_pairs(&f))),
        nav,
    })
}

/// Every job matching the filters, as CSV (walks the pages server-side, capped).
pub async fn jobs_csv(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<RunsQuery>,
) -> PageResult<Response> {
    let f = filters(&state, &who, &q).await?;
    let mut csv = Csv::new(&[
        "id",
        "kind",
        "status",
        "project",
        "created_by",
        "created_at_ms",
        "started_at_ms",
        "finished_at_ms",
        "duration_s",
        "payload",
        "last_error",
    ]);
    let (db, scope, f) = (&state.db, who.scope(), &f);
    export::for_each_row(
        |cursor| async move {
            Ok(dashboards::list_jobs(
                db,
                scope,
                f.project,
                f.kind.as_deref(),
                cursor.as_deref(),
                export::ROWS_PER_PAGE,
            )
            .await?)
        },
        |j| {
            csv.row([
                j.id.clone(),
                j.kind.clone(),
                j.status.clone(),
                j.project.clone().unwrap_or_default(),
                j.author.clone().unwrap_or_default(),
                j.created_at.to_string(),
                j.started_at.map(|v| v.to_string()).unwrap_or_default(),
                j.finished_at.map(|v| v.to_string()).unwrap_or_default(),
                cell(j.duration_s()),
                j.payload.clone(),
                j.last_error.clone().unwrap_or_default(),
            ])
        },
    )
    .await?;
    Ok(download(
        "text/csv; charset=utf-8",
        "jobs.csv",
        csv.finish(),
    ))
}

pub async fn sets_csv(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<RunsQuery>,
) -> PageResult<Response> {
    let f = filters(&state, &who, &q).await?;
    let filter = SetRunFilter {
        project_id: f.project,
        method: f.method.clone(),
        ..SetRunFilter::default()
    };
    let mut csv = Csv::new(&[
        "id",
        "project",
        "object",
        "method",
        "alpha_deg",
        "created_by",
        "created_at",
        "job_id",
        "job_duration_s",
        "grasps",
        "kept_ratio",
        "success_rate",
        "mean_score",
        "review_state",
        "params",
    ]);
    let (db, scope, filter) = (&state.db, who.scope(), &filter);
    export::for_each_row(
        |cursor| async move {
            let page = export::page_after(cursor.as_deref())?;
            Ok(dashboards::list_set_runs(db, scope, filter, &page).await?)
        },
        |s| {
            csv.row([
                s.id.to_string(),
                s.project.clone(),
                s.object.clone(),
                s.method.clone(),
                cell(s.alpha_deg),
                s.author.clone().unwrap_or_default(),
                s.created_at.clone(),
                s.job_id.clone().unwrap_or_default(),
                cell(s.job_s),
                s.grasp_count.to_string(),
                cell(s.kept_ratio()),
                cell(s.success_rate()),
                cell(s.mean_score),
                review_state_name(s.review_state).into(),
                s.params.clone(),
            ])
        },
    )
    .await?;
    Ok(download(
        "text/csv; charset=utf-8",
        "grasp-sets.csv",
        csv.finish(),
    ))
}

/// Every benchmark run matching the project filter, as CSV (walks the pages, capped).
pub async fn benchmarks_csv(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<RunsQuery>,
) -> PageResult<Response> {
    let f = filters(&state, &who, &q).await?;
    let mut csv = Csv::new(&[
        "id",
        "name",
        "project",
        "job_id",
        "created_by",
        "created_at",
        "duration_s",
        "partial",
        "methods",
        "objects",
        "config",
    ]);
    let (db, scope, project) = (&state.db, who.scope(), f.project);
    export::for_each_row(
        |cursor| async move {
            let page = export::page_after(cursor.as_deref())?;
            Ok(dashboards::list_benchmark_runs(db, scope, project, &page).await?)
        },
        |r| {
            csv.row([
                r.id.to_string(),
                r.name.clone(),
                r.project.clone(),
                r.job_id.clone().unwrap_or_default(),
                r.author.clone().unwrap_or_default(),
                r.created_at.clone(),
                cell(r.duration_s),
                r.partial.to_string(),
                r.methods.to_string(),
                r.objects.to_string(),
                r.config.to_string(),
            ])
        },
    )
    .await?;
    Ok(download(
        "text/csv; charset=utf-8",
        "benchmark-runs.csv",
        csv.finish(),
    ))
}

// ---------------------------------------------------------------------------------
// Side by side
// ---------------------------------------------------------------------------------

#[derive(Debug, Clone, Default, Deserialize)]
pub struct CompareQuery {
    /// `sets` (default) or `benchmark`.
    pub kind: Option<String>,
    pub a: Option<String>,
    pub b: Option<String>,
}

pub struct CompareRow {
    pub label: String,
    pub a: String,
    pub b: String,
    pub differs: bool,
}

#[derive(Template, WebTemplate)]
#[template(path = "dash/compare.html")]
pub struct ComparePage {
    nav: Nav,
    title_a: String,
    title_b: String,
    rows: Vec<CompareRow>,
    plot: Option<String>,
    csv: String,
}

fn row(label: &str, a: String, b: String) -> CompareRow {
    CompareRow {
        label: label.into(),
        differs: a != b,
        a,
        b,
    }
}

async fn visible_set(state: &AppState, who: &Principal, id: i64) -> PageResult<SetRun> {
    let s = dashboards::get_set_run(&state.db, id).await?;
    who.require(state, s.project_id, Role::Viewer, "grasp set")
        .await?;
    Ok(s)
}

/// Two runs side by side (the page and its CSV).
struct Comparison {
    title_a: String,
    title_b: String,
    rows: Vec<CompareRow>,
    plot: Option<String>,
}

pub async fn compare(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<CompareQuery>,
) -> PageResult<ComparePage> {
    let c = comparison(&state, &who, &q).await?;
    let nav = Nav::new(&state, &who, "runs").await?;
    Ok(ComparePage {
        nav,
        title_a: c.title_a,
        title_b: c.title_b,
        rows: c.rows,
        plot: c.plot,
        csv: format!(
            "/dash/runs/compare.csv?{}",
            query(&[
                ("kind", q.kind.clone()),
                ("a", q.a.clone()),
                ("b", q.b.clone())
            ])
        ),
    })
}

/// The comparison table as CSV: `field, a, b, differs`.
pub async fn compare_csv(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<CompareQuery>,
) -> PageResult<Response> {
    let c = comparison(&state, &who, &q).await?;
    let mut csv = Csv::new(&["field", &c.title_a, &c.title_b, "differs"]);
    for r in &c.rows {
        csv.row([
            r.label.clone(),
            r.a.clone(),
            r.b.clone(),
            r.differs.to_string(),
        ]);
    }
    Ok(download(
        "text/csv; charset=utf-8",
        "compare.csv",
        csv.finish(),
    ))
}

async fn comparison(state: &AppState, who: &Principal, q: &CompareQuery) -> PageResult<Comparison> {
    let (Some(a), Some(b)) = (opt_i64("a", &q.a)?, opt_i64("b", &q.b)?) else {
        return Err(PageError(ApiError::bad_request(
            "pick two runs to compare: a=ID and b=ID (choose them on the runs page)",
        )));
    };
    match q.kind.as_deref().map(str::trim) {
        None | Some("") | Some("sets") => {
            let (sa, sb) = (
                visible_set(state, who, a).await?,
                visible_set(state, who, b).await?,
            );
            let (va, vb) = (SetView::from(&sa), SetView::from(&sb));
            let mut rows = vec![
                row("project", va.project.clone(), vb.project.clone()),
                row("object", va.object.clone(), vb.object.clone()),
                row("method", va.method.clone(), vb.method.clone()),
                row("half-angle α", va.alpha.clone(), vb.alpha.clone()),
                row("weights", va.weights.clone(), vb.weights.clone()),
                row("by", va.author.clone(), vb.author.clone()),
                row("created", va.created.clone(), vb.created.clone()),
                row(
                    "job",
                    sa.job_id.clone().unwrap_or_else(|| "–".into()),
                    sb.job_id.clone().unwrap_or_else(|| "–".into()),
                ),
                row("took", va.duration.clone(), vb.duration.clone()),
                row("grasps", va.grasps.to_string(), vb.grasps.to_string()),
                row("kept ratio", va.kept.clone(), vb.kept.clone()),
                row("success rate", va.success.clone(), vb.success.clone()),
                row("mean score", va.score.clone(), vb.score.clone()),
                row(
                    "annotations",
                    sa.annotations.to_string(),
                    sb.annotations.to_string(),
                ),
                row("review state", va.state.clone(), vb.state.clone()),
            ];
            rows.push(row("params", sa.params.clone(), sb.params.clone()));
            let mut series = Vec::new();
            for s in [&sa, &sb] {
                let curve = dashboards::set_success_curve(&state.db, s.id).await?;
                if !curve.is_empty() {
                    series.push(Series {
                        label: format!("#{} {}", s.id, s.method),
                        points: curve,
                        point_titles: Vec::new(),
                    });
                }
            }
            let plot = (!series.is_empty()).then(|| {
                plots::render(&Chart {
                    title: "Cumulative success, best score first".into(),
                    x_label: "fraction of evaluated grasps taken (by score)".into(),
                    y_label: "success rate (fraction)".into(),
                    x_range: Some((0.0, 1.0)),
                    y_range: Some((0.0, 1.0)),
                    kind: ChartKind::Line,
                    series,
                    id: "compare-plot".into(),
                })
            });
            Ok(Comparison {
                title_a: format!("grasp set #{}", sa.id),
                title_b: format!("grasp set #{}", sb.id),
                rows,
                plot,
            })
        }
        Some("benchmark") => {
            let ra = dashboards::get_benchmark_run(&state.db, a).await?;
            who.require(state, ra.project_id, Role::Viewer, "benchmark run")
                .await?;
            let rb = dashboards::get_benchmark_run(&state.db, b).await?;
            who.require(state, rb.project_id, Role::Viewer, "benchmark run")
                .await?;
            let ma = dashboards::benchmark_metrics(&state.db, a, None, None).await?;
            let mb = dashboards::benchmark_metrics(&state.db, b, None, None).await?;
            let mut rows = vec![
                row("project", ra.project.clone(), rb.project.clone()),
                row(
                    "by",
                    ra.author.clone().unwrap_or_default(),
                    rb.author.clone().unwrap_or_default(),
                ),
                row(
                    "created",
                    format::stamp(&ra.created_at),
                    format::stamp(&rb.created_at),
                ),
                row(
                    "took",
                    format::duration(ra.duration_s),
                    format::duration(rb.duration_s),
                ),
                row("objects", ra.objects.to_string(), rb.objects.to_string()),
                row("config", ra.config.to_string(), rb.config.to_string()),
            ];
            let mut keys: Vec<(String, f64)> = ma
                .iter()
                .chain(mb.iter())
                .map(|m| (m.method.clone(), m.alpha_deg))
                .collect();
            keys.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)));
            keys.dedup();
            for (method, alpha) in keys {
                let pick = |ms: &[dashboards::MetricRow]| {
                    ms.iter()
                        .find(|m| m.method == method && m.alpha_deg == alpha)
                        .map_or_else(
                            || "–".to_string(),
                            |m| format!("{} / {}", format::num3(m.auc), format::pct(m.kept_ratio)),
                        )
                };
                rows.push(row(
                    &format!("{method} α = {} (AUC / kept)", degrees(alpha)),
                    pick(&ma),
                    pick(&mb),
                ));
            }
            let plot = benchmark_curves(&ra, &ma, &rb, &mb).map(|c| plots::render(&c));
            Ok(Comparison {
                title_a: format!("benchmark #{} {}", ra.id, ra.name),
                title_b: format!("benchmark #{} {}", rb.id, rb.name),
                rows,
                plot,
            })
        }
        Some(other) => Err(PageError(ApiError::bad_request(format!(
            "kind must be sets or benchmark, got {other:?}"
        )))),
    }
}

/// Both runs' success-over-coverage curves at the smallest half-angle they share, one
/// series per run and method with its AUC in the legend.
fn benchmark_curves(
    ra: &dashboards::BenchmarkRun,
    ma: &[dashboards::MetricRow],
    rb: &dashboards::BenchmarkRun,
    mb: &[dashboards::MetricRow],
) -> Option<Chart> {
    let mut shared: Vec<f64> = ma
        .iter()
        .map(|m| m.alpha_deg)
        .filter(|a| mb.iter().any(|m| m.alpha_deg == *a))
        .collect();
    shared.sort_by(f64::total_cmp);
    let alpha = *shared.first()?;
    let mut series = Vec::new();
    for (tag, run, metrics) in [("A", ra, ma), ("B", rb, mb)] {
        for m in metrics
            .iter()
            .filter(|m| m.alpha_deg == alpha && !m.curve.is_empty())
        {
            series.push(Series {
                label: format!(
                    "{tag} #{} {} (AUC {})",
                    run.id,
                    m.method,
                    format::num3(m.auc)
                ),
                points: m.curve.clone(),
                point_titles: Vec::new(),
            });
        }
    }
    if series.is_empty() {
        return None;
    }
    Some(super::methods::coverage_chart(
        alpha,
        series,
        "compare-plot".into(),
    ))
}
