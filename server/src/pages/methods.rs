//! The methods dashboard: the paper's Table I (AUC / kept ratio per half-angle, best in
//! bold), the success-over-coverage curves of every method with the AUC in the legend,
//! the per-object breakdown (Table II) and a scatter of any two metrics. The source is
//! a registered benchmark run, or the stored grasp sets of the projects one can see.

use askama::Template;
use askama_web::WebTemplate;
use axum::Json;
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::Response;
use capgrasp_store::dashboards::{self, BenchmarkRun, NewBenchmarkRun, SetMetricFilter};
use capgrasp_store::{PageRequest, Role};
use serde::Deserialize;

use super::format::{self, Csv, cell, degrees, opt_num3, opt_pct, query};
use super::plots::{self, Chart, ChartKind, Series};
use super::{
    Nav, PageError, PageResult, PageUser, checked_project, download, opt_f64, opt_i64, opt_str,
};
use crate::app::AppState;
use crate::auth::{Auth, Principal};
use crate::error::{ApiError, ApiResult};
use crate::extract::ApiJson;

/// The dashboard's query string; every value optional, empty means "any".
#[derive(Debug, Clone, Default, Deserialize)]
pub struct MethodsQuery {
    pub project: Option<String>,
    pub run: Option<String>,
    /// `benchmark` (default when a run exists) or `sets`.
    pub source: Option<String>,
    pub object: Option<String>,
    pub method: Option<String>,
    pub alpha: Option<String>,
    /// `method`, `auc`, `kept` or `success`.
    pub sort: Option<String>,
    /// `asc` or `desc`.
    pub dir: Option<String>,
    /// Scatter axes: a [`Metric`] name each.
    pub x: Option<String>,
    pub y: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Benchmark,
    Sets,
}

/// A metric the scatter can put on an axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    KeptRatio,
    SuccessRate,
    Auc,
    SamplingTime,
    Alpha,
    Grasps,
}

impl Metric {
    pub const ALL: [Metric; 6] = [
        Self::KeptRatio,
        Self::SuccessRate,
        Self::Auc,
        Self::SamplingTime,
        Self::Alpha,
        Self::Grasps,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::KeptRatio => "kept_ratio",
            Self::SuccessRate => "success_rate",
            Self::Auc => "auc",
            Self::SamplingTime => "sampling_time",
            Self::Alpha => "alpha",
            Self::Grasps => "grasps",
        }
    }

    /// Axis caption with its unit.
    pub fn caption(self) -> &'static str {
        match self {
            Self::KeptRatio => "kept ratio (fraction of grasps in the cone)",
            Self::SuccessRate => "success rate (fraction of simulated grasps)",
            Self::Auc => "AUC of success over coverage",
            Self::SamplingTime => "sampling time (s per sector / job)",
            Self::Alpha => "cone half-angle α (degrees)",
            Self::Grasps => "grasps (count)",
        }
    }

    fn parse(name: &str, v: Option<&str>, default: Metric) -> PageResult<Metric> {
        match v.map(str::trim) {
            None | Some("") => Ok(default),
            Some(s) => Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
                PageError(ApiError::bad_request(format!(
                    "{name} must be one of kept_ratio, success_rate, auc, sampling_time, alpha, grasps; got {s:?}"
                )))
            }),
        }
    }

    fn of(self, p: &Point) -> Option<f64> {
        match self {
            Self::KeptRatio => p.kept_ratio,
            Self::SuccessRate => p.success_rate,
            Self::Auc => p.auc,
            Self::SamplingTime => p.sampling_time_s,
            Self::Alpha => p.alpha_deg,
            Self::Grasps => Some(p.grasps as f64),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SortKey {
    Method,
    Auc,
    Kept,
    Success,
}

/// One method at one half-angle, from either source.
#[derive(Debug, Clone)]
pub struct Point {
    pub method: String,
    /// None: grasp sets without a constraint.
    pub alpha_deg: Option<f64>,
    pub auc: Option<f64>,
    pub kept_ratio: Option<f64>,
    pub success_rate: Option<f64>,
    pub grasps: i64,
    pub sampling_time_s: Option<f64>,
    pub curve: Vec<[f64; 2]>,
}

/// The parsed, permission-checked filters.
struct Filters {
    project: Option<i64>,
    run: Option<BenchmarkRun>,
    source: Source,
    object: Option<String>,
    method: Option<String>,
    alpha: Option<f64>,
    sort: SortKey,
    desc: bool,
    x: Metric,
    y: Metric,
}

impl Filters {
    /// The query string that reproduces these filters (for links and downloads).
    fn query(&self, overrides: &[(&str, Option<String>)]) -> String {
        let mut pairs: Vec<(&str, Option<String>)> = vec![
            ("project", self.project.map(|p| p.to_string())),
            ("run", self.run.as_ref().map(|r| r.id.to_string())),
            (
                "source",
                Some(
                    if self.source == Source::Sets {
                        "sets"
                    } else {
                        "benchmark"
                    }
                    .to_string(),
                ),
            ),
            ("object", self.object.clone()),
            ("method", self.method.clone()),
            ("alpha", self.alpha.map(|a| a.to_string())),
            (
                "sort",
                Some(
                    match self.sort {
                        SortKey::Method => "method",
                        SortKey::Auc => "auc",
                        SortKey::Kept => "kept",
                        SortKey::Success => "success",
                    }
                    .to_string(),
                ),
            ),
            (
                "dir",
                Some(if self.desc { "desc" } else { "asc" }.to_string()),
            ),
            ("x", Some(self.x.name().to_string())),
            ("y", Some(self.y.name().to_string())),
        ];
        for (k, v) in overrides {
            if let Some(slot) = pairs.iter_mut().find(|(name, _)| name == k) {
                slot.1 = v.clone();
            } else {
                pairs.push((k, v.clone()));
            }
        }
        query(&pairs)
    }
}

async fn parse_filters(state: &AppState, who: &Principal, q: &MethodsQuery) -> PageResult<Filters> {
    let project = checked_project(state, who, opt_i64("project", &q.project)?).await?;
    let wants_sets = matches!(q.source.as_deref().map(str::trim), Some("sets"));
    if let Some(s) = q.source.as_deref().map(str::trim).filter(|s| !s.is_empty())
        && s != "sets"
        && s != "benchmark"
    {
        return Err(PageError(ApiError::bad_request(format!(
            "source must be benchmark or sets, got {s:?}"
        ))));
    }
    let run = match opt_i64("run", &q.run)? {
        Some(id) => {
            let run = dashboards::get_benchmark_run(&state.db, id).await?;
            who.require(state, run.project_id, Role::Viewer, "benchmark run")
                .await?;
            Some(run)
        }
        None if !wants_sets => {
            let page = PageRequest {
                before: None,
                limit: 1,
            };
            dashboards::list_benchmark_runs(&state.db, who.scope(), project, &page)
                .await?
                .items
                .into_iter()
                .next()
        }
        None => None,
    };
    let source = if wants_sets || run.is_none() {
        Source::Sets
    } else {
        Source::Benchmark
    };
    let sort = match q.sort.as_deref().map(str::trim) {
        None | Some("") | Some("method") => SortKey::Method,
        Some("auc") => SortKey::Auc,
        Some("kept") => SortKey::Kept,
        Some("success") => SortKey::Success,
        Some(s) => {
            return Err(PageError(ApiError::bad_request(format!(
                "sort must be method, auc, kept or success; got {s:?}"
            ))));
        }
    };
    let desc = match q.dir.as_deref().map(str::trim) {
        None | Some("") => sort != SortKey::Method,
        Some("asc") => false,
        Some("desc") => true,
        Some(s) => {
            return Err(PageError(ApiError::bad_request(format!(
                "dir must be asc or desc; got {s:?}"
            ))));
        }
    };
    let x = Metric::parse("x", q.x.as_deref(), Metric::KeptRatio)?;
    let y = Metric::parse(
        "y",
        q.y.as_deref(),
        if source == Source::Benchmark {
            Metric::Auc
        } else {
            Metric::SuccessRate
        },
    )?;
    Ok(Filters {
        project,
        run,
        source,
        object: opt_str(&q.object),
        method: opt_str(&q.method),
        alpha: opt_f64("alpha", &q.alpha)?,
        sort,
        desc,
        x,
        y,
    })
}

/// The points the filters select, and (unfiltered by method/alpha) the choices.
async fn points(
    state: &AppState,
    who: &Principal,
    f: &Filters,
) -> PageResult<(Vec<Point>, Vec<String>, Vec<f64>)> {
    let all: Vec<Point> = match (&f.source, &f.run) {
        (Source::Benchmark, Some(run)) => {
            dashboards::benchmark_metrics(&state.db, run.id, None, None)
                .await?
                .into_iter()
                .map(|m| Point {
                    method: m.method,
                    alpha_deg: Some(m.alpha_deg),
                    auc: Some(m.auc),
                    kept_ratio: Some(m.kept_ratio),
                    success_rate: Some(m.success_rate),
                    grasps: m.grasps,
                    sampling_time_s: m.sampling_time_s,
                    curve: m.curve,
                })
                .collect()
        }
        _ => {
            let object_id = opt_i64("object", &f.object)?;
            let filter = SetMetricFilter {
                project_id: f.project,
                object_id,
                method: None,
                alpha_deg: None,
            };
            dashboards::grasp_set_metrics(&state.db, who.scope(), &filter)
                .await?
                .into_iter()
                .map(|m| Point {
                    kept_ratio: m.kept_ratio,
                    success_rate: m.success_rate(),
                    method: m.method,
                    alpha_deg: m.alpha_deg,
                    auc: None,
                    grasps: m.grasps,
                    sampling_time_s: m.mean_job_s,
                    curve: Vec::new(),
                })
                .collect()
        }
    };
    let mut methods: Vec<String> = all.iter().map(|p| p.method.clone()).collect();
    methods.sort();
    methods.dedup();
    let mut alphas: Vec<f64> = all.iter().filter_map(|p| p.alpha_deg).collect();
    alphas.sort_by(f64::total_cmp);
    alphas.dedup();
    let chosen = all
        .into_iter()
        .filter(|p| f.method.as_ref().is_none_or(|m| &p.method == m))
        .filter(|p| {
            f.alpha
                .is_none_or(|a| p.alpha_deg.is_some_and(|x| (x - a).abs() < 1e-9))
        })
        .collect();
    Ok((chosen, methods, alphas))
}

// ---------------------------------------------------------------------------------
// Table I
// ---------------------------------------------------------------------------------

pub struct TableCell {
    pub present: bool,
    pub method: String,
    pub alpha: String,
    /// The raw stored value of the first metric (AUC, or success rate for sets).
    pub raw: String,
    pub first: String,
    pub first_best: bool,
    pub kept: String,
    pub kept_best: bool,
}

pub struct TableRow {
    pub method: String,
    pub cells: Vec<TableCell>,
}

pub struct TableOne {
    /// `AUC` for a benchmark run, `success` for grasp sets.
    pub first_metric: &'static str,
    pub alphas: Vec<String>,
    pub rows: Vec<TableRow>,
}

fn alpha_key(a: Option<f64>) -> String {
    a.map_or_else(|| "none".into(), |a| a.to_string())
}

fn table_one(points: &[Point], f: &Filters) -> TableOne {
    let first = |p: &Point| {
        if f.source == Source::Benchmark {
            p.auc
        } else {
            p.success_rate
        }
    };
    let mut alphas: Vec<Option<f64>> = points.iter().map(|p| p.alpha_deg).collect();
    alphas.sort_by(|a, b| match (a, b) {
        (Some(a), Some(b)) => a.total_cmp(b),
        (None, None) => std::cmp::Ordering::Equal,
        (None, _) => std::cmp::Ordering::Greater,
        (_, None) => std::cmp::Ordering::Less,
    });
    alphas.dedup();
    let mut methods: Vec<String> = points.iter().map(|p| p.method.clone()).collect();
    methods.sort();
    methods.dedup();
    let find = |m: &str, a: Option<f64>| points.iter().find(|p| p.method == m && p.alpha_deg == a);
    let best = |a: Option<f64>, metric: &dyn Fn(&Point) -> Option<f64>| {
        points
            .iter()
            .filter(|p| p.alpha_deg == a)
            .filter_map(metric)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mean = |m: &str, metric: &dyn Fn(&Point) -> Option<f64>| {
        let v: Vec<f64> = points
            .iter()
            .filter(|p| p.method == m)
            .filter_map(metric)
            .collect();
        if v.is_empty() {
            f64::NEG_INFINITY
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    match f.sort {
        SortKey::Method => {}
        key => {
            let metric = move |p: &Point| match key {
                SortKey::Auc => p.auc,
                SortKey::Kept => p.kept_ratio,
                _ => p.success_rate,
            };
            methods.sort_by(|a, b| mean(a, &metric).total_cmp(&mean(b, &metric)));
        }
    }
    if f.desc {
        methods.reverse();
    }
    let rows = methods
        .iter()
        .map(|m| TableRow {
            method: m.clone(),
            cells: alphas
                .iter()
                .map(|&a| match find(m, a) {
                    Some(p) => {
                        let v = first(p);
                        let best_first = best(a, &first);
                        let best_kept = best(a, &|p: &Point| p.kept_ratio);
                        TableCell {
                            present: true,
                            method: m.clone(),
                            alpha: alpha_key(a),
                            raw: v.map(|v| v.to_string()).unwrap_or_default(),
                            first: if f.source == Source::Benchmark {
                                opt_num3(v)
                            } else {
                                opt_pct(v)
                            },
                            first_best: v.is_some_and(|v| (v - best_first).abs() < 1e-12),
                            kept: opt_pct(p.kept_ratio),
                            kept_best: p.kept_ratio.is_some_and(|k| (k - best_kept).abs() < 1e-12),
                        }
                    }
                    None => TableCell {
                        present: false,
                        method: m.clone(),
                        alpha: alpha_key(a),
                        raw: String::new(),
                        first: String::new(),
                        first_best: false,
                        kept: String::new(),
                        kept_best: false,
                    },
                })
                .collect(),
        })
        .collect();
    TableOne {
        first_metric: if f.source == Source::Benchmark {
            "AUC"
        } else {
            "success"
        },
        alphas: alphas
            .iter()
            .map(|a| a.map_or_else(|| "no cone".into(), degrees))
            .collect(),
        rows,
    }
}

// ---------------------------------------------------------------------------------
// Plots
// ---------------------------------------------------------------------------------

fn curve_chart(points: &[Point], alpha: f64, id: String) -> Chart {
    let mut series: Vec<Series> = points
        .iter()
        .filter(|p| p.alpha_deg == Some(alpha) && !p.curve.is_empty())
        .map(|p| Series {
            label: format!("{} (AUC {})", p.method, opt_num3(p.auc)),
            points: p.curve.clone(),
            point_titles: Vec::new(),
        })
        .collect();
    series.sort_by(|a, b| a.label.cmp(&b.label));
    coverage_chart(alpha, series, id)
}

/// A success-over-coverage line chart at half-angle `alpha`: the x-axis ends a little
/// past the largest coverage reached (at most 1), the y-axis spans 0..1.
pub(super) fn coverage_chart(alpha: f64, series: Vec<Series>, id: String) -> Chart {
    let xmax = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p[0]))
        .fold(0.0f64, f64::max);
    Chart {
        title: format!("Success over coverage, α = {}", degrees(alpha)),
        x_label: "coverage (fraction of ground-truth grasps)".into(),
        y_label: "success rate (fraction)".into(),
        x_range: Some((
            0.0,
            if xmax > 0.0 {
                (xmax * 1.05).min(1.0)
            } else {
                1.0
            },
        )),
        y_range: Some((0.0, 1.0)),
        kind: ChartKind::Line,
        series,
        id,
    }
}

fn scatter_chart(points: &[Point], x: Metric, y: Metric) -> Chart {
    let mut methods: Vec<&str> = points.iter().map(|p| p.method.as_str()).collect();
    methods.sort();
    methods.dedup();
    let series = methods
        .iter()
        .map(|m| {
            let mine: Vec<&Point> = points
                .iter()
                .filter(|p| p.method == *m)
                .filter(|p| x.of(p).is_some() && y.of(p).is_some())
                .collect();
            Series {
                label: (*m).to_string(),
                points: mine
                    .iter()
                    .map(|p| [x.of(p).unwrap_or(0.0), y.of(p).unwrap_or(0.0)])
                    .collect(),
                point_titles: mine
                    .iter()
                    .map(|p| {
                        format!(
                            "{m}, α = {}: {} = {:.4}, {} = {:.4}",
                            p.alpha_deg.map_or_else(|| "no cone".into(), degrees),
                            x.name(),
                            x.of(p).unwrap_or(0.0),
                            y.name(),
                            y.of(p).unwrap_or(0.0)
                        )
                    })
                    .collect(),
            }
        })
        .filter(|s| !s.points.is_empty())
        .collect();
    Chart {
        title: format!("{} vs {}", y.name(), x.name()),
        x_label: x.caption().into(),
        y_label: y.caption().into(),
        x_range: None,
        y_range: None,
        kind: ChartKind::Scatter,
        series,
        id: "scatter-plot".into(),
    }
}

// ---------------------------------------------------------------------------------
// Table II
// ---------------------------------------------------------------------------------

pub struct BreakdownRow {
    pub object: String,
    pub cells: Vec<BreakdownCell>,
}

pub struct BreakdownCell {
    pub present: bool,
    pub successes: i64,
    pub grasps: i64,
    pub best: bool,
}

pub struct Breakdown {
    pub methods: Vec<String>,
    pub rows: Vec<BreakdownRow>,
}

async fn breakdown(state: &AppState, f: &Filters) -> PageResult<Option<Breakdown>> {
    let Some(run) = f.run.as_ref().filter(|_| f.source == Source::Benchmark) else {
        return Ok(None);
    };
    let rows = dashboards::object_breakdown(
        &state.db,
        run.id,
        f.object.as_deref(),
        f.method.as_deref(),
        f.alpha,
    )
    .await?;
    let mut methods: Vec<String> = rows.iter().map(|r| r.method.clone()).collect();
    methods.sort();
    methods.dedup();
    let mut objects: Vec<String> = rows.iter().map(|r| r.object.clone()).collect();
    objects.dedup();
    let table = objects
        .into_iter()
        .map(|o| {
            let mine: Vec<_> = rows.iter().filter(|r| r.object == o).collect();
            let best = mine.iter().map(|r| r.successes).max().unwrap_or(0);
            BreakdownRow {
                cells: methods
                    .iter()
                    .map(|m| match mine.iter().find(|r| &r.method == m) {
                        Some(r) => BreakdownCell {
                            present: true,
                            successes: r.successes,
                            grasps: r.grasps,
                            best: r.successes == best && best > 0,
                        },
                        None => BreakdownCell {
                            present: false,
                            successes: 0,
                            grasps: 0,
                            best: false,
                        },
                    })
                    .collect(),
                object: o,
            }
        })
        .collect();
    Ok(Some(Breakdown {
        methods,
        rows: table,
    }))
}

// ---------------------------------------------------------------------------------
// Handlers
// ---------------------------------------------------------------------------------

pub struct Choice {
    pub value: String,
    pub label: String,
    pub selected: bool,
}

pub struct CurvePlot {
    pub svg: String,
    pub svg_url: String,
    pub id: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "dash/methods.html")]
pub struct MethodsPage {
    nav: Nav,
    is_benchmark: bool,
    run: Option<RunSummary>,
    projects: Vec<Choice>,
    runs: Vec<Choice>,
    objects: Vec<Choice>,
    methods: Vec<Choice>,
    alphas: Vec<Choice>,
    x_metrics: Vec<Choice>,
    y_metrics: Vec<Choice>,
    table: TableOne,
    sort_links: Vec<(String, String)>,
    curves: Vec<CurvePlot>,
    scatter_svg: String,
    scatter_url: String,
    breakdown: Option<Breakdown>,
    table_csv: String,
    objects_csv: String,
}

pub struct RunSummary {
    pub id: i64,
    pub name: String,
    pub project: String,
    pub author: String,
    pub created_at: String,
    pub duration: String,
    pub config: String,
    pub objects: i64,
    pub partial: bool,
    /// The benchmark job that produced the run (empty for imported runs).
    pub job_id: String,
    /// The whole run as CSV, one row per object, method, half-angle and sector.
    pub export_csv: String,
}

fn choices<T: PartialEq>(
    items: impl IntoIterator<Item = (T, String, String)>,
    selected: Option<&T>,
) -> Vec<Choice> {
    items
        .into_iter()
        .map(|(v, value, label)| Choice {
            selected: selected == Some(&v),
            value,
            label,
        })
        .collect()
}

pub async fn page(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<MethodsQuery>,
) -> PageResult<MethodsPage> {
    let f = parse_filters(&state, &who, &q).await?;
    let nav = Nav::new(&state, &who, "methods").await?;
    let (pts, all_methods, all_alphas) = points(&state, &who, &f).await?;
    let table = table_one(&pts, &f);
    let curves = if f.source == Source::Benchmark {
        let mut alphas: Vec<f64> = pts.iter().filter_map(|p| p.alpha_deg).collect();
        alphas.sort_by(f64::total_cmp);
        alphas.dedup();
        alphas
            .into_iter()
            .map(|a| {
                let id = format!("curves-plot-{}", a.to_string().replace('.', "_"));
                CurvePlot {
                    svg: plots::render(&curve_chart(&pts, a, id.clone())),
                    svg_url: format!(
                        "/dash/methods/curves.svg?{}",
                        f.query(&[("alpha", Some(a.to_string()))])
                    ),
                    id,
                }
            })
            .collect()
    } else {
        Vec::new()
    };
    let scatter_svg = plots::render(&scatter_chart(&pts, f.x, f.y));
    let breakdown = breakdown(&state, &f).await?;

    let runs_page = PageRequest {
        before: None,
        limit: 100,
    };
    let runs =
        dashboards::list_benchmark_runs(&state.db, who.scope(), f.project, &runs_page).await?;
    let run_id = f.run.as_ref().map(|r| r.id);
    let objects = match (&f.source, &f.run) {
        (Source::Benchmark, Some(run)) => {
            let names = dashboards::run_objects(&state.db, run.id).await?;
            choices(
                names.into_iter().map(|n| (n.clone(), n.clone(), n)),
                f.object.as_ref(),
            )
        }
        _ => {
            let list = dashboards::set_objects(&state.db, who.scope(), f.project).await?;
            let sel = opt_i64("object", &f.object)?;
            choices(
                list.into_iter()
                    .map(|(id, n)| (id, id.to_string(), format!("{n} (#{id})"))),
                sel.as_ref(),
            )
        }
    };
    let mut sort_links = Vec::new();
    for (key, label) in [
        ("method", "method"),
        ("auc", "AUC"),
        ("kept", "kept ratio"),
        ("success", "success rate"),
    ] {
        if key == "auc" && f.source == Source::Sets {
            continue;
        }
        sort_links.push((
            label.to_string(),
            format!(
                "/dash/methods?{}",
                f.query(&[("sort", Some(key.into())), ("dir", None)])
            ),
        ));
    }
    let page = MethodsPage {
        is_benchmark: f.source == Source::Benchmark,
        run: f.run.as_ref().map(|r| RunSummary {
            id: r.id,
            name: r.name.clone(),
            project: r.project.clone(),
            author: r.author.clone().unwrap_or_else(|| "–".into()),
            created_at: format::stamp(&r.created_at),
            duration: format::duration(r.duration_s),
            config: serde_json::to_string(&r.config).unwrap_or_default(),
            objects: r.objects,
            partial: r.partial,
            job_id: r.job_id.clone().unwrap_or_default(),
            export_csv: format!("/api/v1/benchmark-runs/{}/export.csv", r.id),
        }),
        projects: choices(
            nav.projects
                .iter()
                .map(|(id, n)| (*id, id.to_string(), n.clone())),
            f.project.as_ref(),
        ),
        runs: choices(
            runs.items.iter().map(|r| {
                (
                    r.id,
                    r.id.to_string(),
                    format!("#{} {} ({})", r.id, r.name, format::stamp(&r.created_at)),
                )
            }),
            run_id.as_ref(),
        ),
        objects,
        methods: choices(
            all_methods
                .iter()
                .map(|m| (m.clone(), m.clone(), m.clone())),
            f.method.as_ref(),
        ),
        alphas: all_alphas
            .iter()
            .map(|a| Choice {
                value: a.to_string(),
                label: degrees(*a),
                selected: f.alpha.is_some_and(|x| (x - a).abs() < 1e-9),
            })
            .collect(),
        x_metrics: Metric::ALL
            .iter()
            .map(|m| Choice {
                value: m.name().into(),
                label: m.caption().into(),
                selected: *m == f.x,
            })
            .collect(),
        y_metrics: Metric::ALL
            .iter()
            .map(|m| Choice {
                value: m.name().into(),
                label: m.caption().into(),
                selected: *m == f.y,
            })
            .collect(),
        table,
        sort_links,
        curves,
        scatter_svg,
        scatter_url: format!("/dash/methods/scatter.svg?{}", f.query(&[])),
        breakdown,
        table_csv: format!("/dash/methods/table.csv?{}", f.query(&[])),
        objects_csv: format!("/dash/methods/objects.csv?{}", f.query(&[])),
        nav,
    };
    Ok(page)
}

/// Table I as CSV (one row per method and half-angle).
pub async fn table_csv(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<MethodsQuery>,
) -> PageResult<Response> {
    let f = parse_filters(&state, &who, &q).await?;
    let (pts, _, _) = points(&state, &who, &f).await?;
    let mut csv = Csv::new(&[
        "method",
        "alpha_deg",
        "auc",
        "kept_ratio",
        "success_rate",
        "grasps",
        "sampling_time_s",
    ]);
    for p in &pts {
        csv.row([
            p.method.clone(),
            cell(p.alpha_deg),
            cell(p.auc),
            cell(p.kept_ratio),
            cell(p.success_rate),
            p.grasps.to_string(),
            cell(p.sampling_time_s),
        ]);
    }
    let name = match &f.run {
        Some(r) if f.source == Source::Benchmark => format!("benchmark-{}-table1.csv", r.id),
        _ => "grasp-sets-table1.csv".into(),
    };
    Ok(download("text/csv; charset=utf-8", &name, csv.finish()))
}

/// Table II as CSV (one row per object and method).
pub async fn objects_csv(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<MethodsQuery>,
) -> PageResult<Response> {
    let f = parse_filters(&state, &who, &q).await?;
    let run = f
        .run
        .as_ref()
        .filter(|_| f.source == Source::Benchmark)
        .ok_or_else(|| {
            PageError(ApiError::bad_request(
                "the per-object breakdown needs a benchmark run (run=ID)",
            ))
        })?;
    let rows = dashboards::object_breakdown(
        &state.db,
        run.id,
        f.object.as_deref(),
        f.method.as_deref(),
        f.alpha,
    )
    .await?;
    let mut csv = Csv::new(&[
        "object",
        "method",
        "grasps",
        "kept",
        "successes",
        "success_rate",
    ]);
    for r in rows {
        let rate = (r.grasps > 0).then(|| r.successes as f64 / r.grasps as f64);
        csv.row([
            r.object,
            r.method,
            r.grasps.to_string(),
            r.kept.to_string(),
            r.successes.to_string(),
            cell(rate),
        ]);
    }
    Ok(download(
        "text/csv; charset=utf-8",
        &format!("benchmark-{}-objects.csv", run.id),
        csv.finish(),
    ))
}

/// The curves of one half-angle as a standalone SVG file.
pub async fn curves_svg(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<MethodsQuery>,
) -> PageResult<Response> {
    let f = parse_filters(&state, &who, &q).await?;
    let alpha = f.alpha.ok_or_else(|| {
        PageError(ApiError::bad_request(
            "name the half-angle of the curves (alpha=DEGREES)",
        ))
    })?;
    let run = f
        .run
        .as_ref()
        .filter(|_| f.source == Source::Benchmark)
        .ok_or_else(|| {
            PageError(ApiError::bad_request(
                "curves need a benchmark run (run=ID)",
            ))
        })?;
    let (pts, _, _) = points(&state, &who, &f).await?;
    let svg = plots::render(&curve_chart(&pts, alpha, "curves-plot".into()));
    Ok(download(
        "image/svg+xml",
        &format!("benchmark-{}-curves-{}.svg", run.id, alpha),
        svg,
    ))
}

pub async fn scatter_svg(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<MethodsQuery>,
) -> PageResult<Response> {
    let f = parse_filters(&state, &who, &q).await?;
    let (pts, _, _) = points(&state, &who, &f).await?;
    let svg = plots::render(&scatter_chart(&pts, f.x, f.y));
    Ok(download(
        "image/svg+xml",
        &format!("scatter-{}-{}.svg", f.y.name(), f.x.name()),
        svg,
    ))
}

/// Register a finished benchmark run (JSON [`NewBenchmarkRun`]); annotators and up.
/// This is how a benchmark job's results reach the dashboards.
pub async fn register_run(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(run): ApiJson<NewBenchmarkRun>,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    who.require(&state, run.project_id, Role::Annotator, "project")
        .await?;
    let id = dashboards::register_benchmark_run(&state.db, &run, Some(who.user.id)).await?;
    Ok((
        StatusCode::CREATED,
        Json(serde_json::json!({"id": id, "dashboard": format!("/dash/methods?run={id}")})),
    ))
}
