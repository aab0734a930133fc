//! Team review: a per-project queue of grasp sets by review state, a set's page with
//! its review history, annotations by author with reviewers' agree/disagree votes, the
//! forms that move a set through unreviewed → in review → accepted / rejected (with a
//! reason), and the project's activity log.

use askama::Template;
use askama_web::WebTemplate;
use axum::Form;
use axum::extract::{Query, State};
use axum::response::{IntoResponse, Redirect, Response};
use capgrasp_store::activity;
use capgrasp_store::dashboards::{self, SetRunFilter};
use capgrasp_store::grasp_sets::ReviewState;
use capgrasp_store::reviews::{self, Verdict};
use capgrasp_store::{Role, Scope};
use serde::Deserialize;

use super::export;
use super::format::{self, Csv, cell, query};
use super::runs::{SetView, review_state_name};
use super::{
    Nav, PageError, PageResult, PageUser, check_csrf, checked_project, download, opt_i64, opt_str,
    page_request,
};
use crate::app::AppState;
use crate::error::ApiError;
use crate::extract::ApiPath;

const STATES: [(ReviewState, &str); 4] = [
    (ReviewState::Unreviewed, "unreviewed"),
    (ReviewState::InReview, "in review"),
    (ReviewState::Accepted, "accepted"),
    (ReviewState::Rejected, "rejected"),
];

fn parse_state(s: &str) -> PageResult<ReviewState> {
    match s.trim() {
        "unreviewed" => Ok(ReviewState::Unreviewed),
        "in_review" => Ok(ReviewState::InReview),
        "accepted" => Ok(ReviewState::Accepted),
        "rejected" => Ok(ReviewState::Rejected),
        other => Err(PageError(ApiError::bad_request(format!(
            "state must be unreviewed, in_review, accepted or rejected; got {other:?}"
        )))),
    }
}

fn parse_verdict(s: &str) -> PageResult<Verdict> {
    match s.trim() {
        "" | "comment" => Ok(Verdict::Comment),
        "agree" => Ok(Verdict::Agree),
        "disagree" => Ok(Verdict::Disagree),
        other => Err(PageError(ApiError::bad_request(format!(
            "verdict must be agree, disagree or comment; got {other:?}"
        )))),
    }
}

fn verdict_name(v: Verdict) -> &'static str {
    match v {
        Verdict::Agree => "agree",
        Verdict::Disagree => "disagree",
        Verdict::Comment => "comment",
    }
}

// ---------------------------------------------------------------------------------
// Queue
// ---------------------------------------------------------------------------------

#[derive(Debug, Clone, Default, Deserialize)]
pub struct QueueQuery {
    pub project: Option<String>,
    /// A review state; empty lists every state.
    pub state: Option<String>,
    pub cursor: Option<String>,
    pub limit: Option<String>,
}

pub struct StateCount {
    pub key: &'static str,
    pub label: &'static str,
    pub count: i64,
    pub url: String,
    pub on: bool,
}

#[derive(Template, WebTemplate)]
#[template(path = "dash/review_queue.html")]
pub struct QueuePage {
    nav: Nav,
    project: String,
    counts: Vec<StateCount>,
    sets: Vec<SetView>,
    next: Option<String>,
    csv: String,
}

pub async fn queue(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<QueueQuery>,
) -> PageResult<QueuePage> {
    let project = checked_project(&state, &who, opt_i64("project", &q.project)?).await?;
    let review_state = opt_str(&q.state).map(|s| parse_state(&s)).transpose()?;
    let page = page_request(&q.cursor, &q.limit, 25)?;
    let filter = SetRunFilter {
        project_id: project,
        review_state,
        ..SetRunFilter::default()
    };
    let sets = dashboards::list_set_runs(&state.db, who.scope(), &filter, &page).await?;
    let mut counts = Vec::new();
    if let Some(p) = project {
        let stored = dashboards::review_counts(&state.db, p).await?;
        for (s, label) in STATES {
            let key = review_state_name(s);
            counts.push(StateCount {
                key,
                label,
                count: stored.iter().find(|(x, _)| *x == s).map_or(0, |(_, n)| *n),
                url: format!(
                    "/dash/review?{}",
                    query(&[
                        ("project", Some(p.to_string())),
                        ("state", Some(key.into()))
                    ])
                ),
                on: review_state == Some(s),
            });
        }
    }
    let next = sets.next_cursor.map(|c| {
        format!(
            "/dash/review?{}",
            query(&[
                ("project", project.map(|p| p.to_string())),
                ("state", opt_str(&q.state)),
                ("limit", opt_str(&q.limit)),
                ("cursor", Some(c)),
            ])
        )
    });
    Ok(QueuePage {
        nav: Nav::new(&state, &who, "review").await?,
        project: project.map(|p| p.to_string()).unwrap_or_default(),
        counts,
        sets: sets.items.iter().map(SetView::from).collect(),
        next,
        csv: format!(
            "/dash/review/queue.csv?{}",
            query(&[
                ("project", project.map(|p| p.to_string())),
                ("state", opt_str(&q.state)),
            ])
        ),
    })
}

/// The queue's sets (same filters, every page, capped) as CSV.
pub async fn queue_csv(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<QueueQuery>,
) -> PageResult<Response> {
    let project = checked_project(&state, &who, opt_i64("project", &q.project)?).await?;
    let review_state = opt_str(&q.state).map(|s| parse_state(&s)).transpose()?;
    let filter = SetRunFilter {
        project_id: project,
        review_state,
        ..SetRunFilter::default()
    };
    let mut csv = Csv::new(&[
        "id",
        "review_state",
        "review_reason",
        "project",
        "object",
        "method",
        "alpha_deg",
        "grasps",
        "kept_ratio",
        "success_rate",
        "created_by",
        "created_at",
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
                review_state_name(s.review_state).into(),
                s.review_reason.clone().unwrap_or_default(),
                s.project.clone(),
                s.object.clone(),
                s.method.clone(),
                cell(s.alpha_deg),
                s.grasp_count.to_string(),
                cell(s.kept_ratio()),
                cell(s.success_rate()),
                s.author.clone().unwrap_or_default(),
                s.created_at.clone(),
            ])
        },
    )
    .await?;
    Ok(download(
        "text/csv; charset=utf-8",
        "review-queue.csv",
        csv.finish(),
    ))
}

// ---------------------------------------------------------------------------------
// One set
// ---------------------------------------------------------------------------------

#[derive(Debug, Clone, Default, Deserialize)]
pub struct SetQuery {
    /// Only this author's annotations.
    pub author: Option<String>,
    pub cursor: Option<String>,
    pub reviews_cursor: Option<String>,
}

pub struct ReviewView {
    pub reviewer: String,
    pub state: &'static str,
    pub verdict: &'static str,
    pub comment: String,
    pub at: String,
}

pub struct AnnotationView {
    pub id: i64,
    pub grasp_idx: i64,
    pub label: String,
    pub comment: String,
    pub author: String,
    pub at: String,
    pub agree: i64,
    pub disagree: i64,
    pub my_vote: String,
}

pub struct AuthorView {
    pub name: String,
    pub good: i64,
    pub bad: i64,
    pub unsure: i64,
    pub url: String,
    pub on: bool,
}

#[derive(Template, WebTemplate)]
#[template(path = "dash/review_set.html")]
pub struct SetPage {
    nav: Nav,
    set: SetView,
    reason: String,
    role: &'static str,
    can_review: bool,
    states: Vec<(&'static str, &'static str, bool)>,
    reviews: Vec<ReviewView>,
    reviews_next: Option<String>,
    authors: Vec<AuthorView>,
    annotations: Vec<AnnotationView>,
    annotations_next: Option<String>,
    all_authors_url: String,
    form: FormEcho,
}

/// What a refused review form was sent with: the page shows it again, the message next
/// to the form, so nothing typed is lost.
#[derive(Debug, Default)]
pub struct FormEcho {
    /// The state form's message; empty when it was not refused.
    pub state_error: String,
    pub state: String,
    pub verdict: String,
    pub comment: String,
    /// The comment form's message.
    pub comment_error: String,
    pub comment_verdict: String,
    pub comment_text: String,
}

pub async fn set_page(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    ApiPath(id): ApiPath<i64>,
    Query(q): Query<SetQuery>,
) -> PageResult<SetPage> {
    render_set_page(&state, &who, id, q, FormEcho::default()).await
}

async fn render_set_page(
    state: &AppState,
    who: &crate::auth::Principal,
    id: i64,
    q: SetQuery,
    form: FormEcho,
) -> PageResult<SetPage> {
    let set = dashboards::get_set_run(&state.db, id).await?;
    let role = who
        .require(state, set.project_id, Role::Viewer, "grasp set")
        .await?;
    let reviews_page = page_request(&q.reviews_cursor, &None, 20)?;
    // The set's own project: the reviews list needs no membership filter beyond the check above.
    let unrestricted = Scope {
        user_id: who.user.id,
        all_projects: true,
    };
    let history = reviews::list(&state.db, unrestricted, None, Some(id), &reviews_page).await?;
    let author = opt_str(&q.author);
    let ann_page = page_request(&q.cursor, &None, 50)?;
    let annotations = dashboards::annotations_with_votes(
        &state.db,
        id,
        who.user.id,
        author.as_deref(),
        &ann_page,
    )
    .await?;
    let base = format!("/dash/review/sets/{id}");
    let authors = dashboards::annotation_authors(&state.db, id)
        .await?
        .into_iter()
        .map(|(name, good, bad, unsure)| {
            let name = name.unwrap_or_else(|| "(deleted user)".into());
            AuthorView {
                url: format!("{base}?{}", query(&[("author", Some(name.clone()))])),
                on: author.as_deref() == Some(name.as_str()),
                name,
                good,
                bad,
                unsure,
            }
        })
        .collect();
    let view = SetView::from(&set);
    // A refused form keeps the state that was picked in it.
    let picked = |s: ReviewState| {
        if form.state.is_empty() {
            s == set.review_state
        } else {
            form.state == review_state_name(s)
        }
    };
    Ok(SetPage {
        nav: Nav::new(state, who, "review").await?,
        reason: set.review_reason.clone().unwrap_or_default(),
        role: role.as_str(),
        can_review: role >= Role::Reviewer,
        states: STATES
            .iter()
            .map(|(s, label)| (review_state_name(*s), *label, picked(*s)))
            .collect(),
        reviews: history
            .items
            .iter()
            .map(|r| ReviewView {
                reviewer: r.reviewer.clone().unwrap_or_else(|| "–".into()),
                state: review_state_name(r.state),
                verdict: verdict_name(r.verdict),
                comment: r.comment.clone(),
                at: format::stamp(&r.created_at),
            })
            .collect(),
        reviews_next: history.next_cursor.map(|c| {
            format!(
                "{base}?{}",
                query(&[("author", author.clone()), ("reviews_cursor", Some(c))])
            )
        }),
        annotations: annotations
            .items
            .iter()
            .map(|a| AnnotationView {
                id: a.id,
                grasp_idx: a.grasp_idx,
                label: a.label.clone(),
                comment: a.comment.clone(),
                author: a.author.clone().unwrap_or_else(|| "(deleted user)".into()),
                at: format::stamp(&a.created_at),
                agree: a.agree,
                disagree: a.disagree,
                my_vote: a.my_vote.clone().unwrap_or_default(),
            })
            .collect(),
        annotations_next: annotations.next_cursor.map(|c| {
            format!(
                "{base}?{}",
                query(&[("author", author.clone()), ("cursor", Some(c))])
            )
        }),
        all_authors_url: base,
        authors,
        set: view,
        form,
    })
}

/// The set's page again with a refused form's input and message, as a 422.
async fn refused(
    state: &AppState,
    who: &crate::auth::Principal,
    id: i64,
    form: FormEcho,
) -> PageResult<Response> {
    let page = render_set_page(state, who, id, SetQuery::default(), form).await?;
    Ok((axum::http::StatusCode::UNPROCESSABLE_ENTITY, page).into_response())
}

#[derive(Debug, Deserialize)]
pub struct StateForm {
    #[serde(default)]
    pub csrf_token: String,
    pub state: String,
    #[serde(default)]
    pub verdict: String,
    #[serde(default)]
    pub comment: String,
}

fn back_to(id: i64) -> Response {
    Redirect::to(&format!("/dash/review/sets/{id}")).into_response()
}

/// Move a set to another review state (reviewers and admins; a viewer gets 403).
pub async fn change_state(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    ApiPath(id): ApiPath<i64>,
    Form(f): Form<StateForm>,
) -> PageResult<Response> {
    check_csrf(&who, &f.csrf_token)?;
    let set = capgrasp_store::grasp_sets::get_grasp_set(&state.db, id).await?;
    who.require(&state, set.project_id, Role::Reviewer, "grasp set")
        .await?;
    let new_state = parse_state(&f.state)?;
    let verdict = parse_verdict(&f.verdict)?;
    let echo = |message: String| FormEcho {
        state_error: message,
        state: f.state.clone(),
        verdict: f.verdict.clone(),
        comment: f.comment.clone(),
        ..FormEcho::default()
    };
    if new_state == ReviewState::Rejected && f.comment.trim().is_empty() {
        let message = "Write the reason for rejecting this set in the comment.".to_string();
        return refused(&state, &who, id, echo(message)).await;
    }
    match reviews::create(
        &state.db,
        id,
        new_state,
        verdict,
        f.comment.trim(),
        who.user.id,
    )
    .await
    {
        Ok(_) => Ok(back_to(id)),
        Err(capgrasp_store::StoreError::Invalid(message)) => {
            refused(&state, &who, id, echo(message)).await
        }
        Err(e) => Err(e.into()),
    }
}

#[derive(Debug, Deserialize)]
pub struct CommentForm {
    #[serde(default)]
    pub csrf_token: String,
    #[serde(default)]
    pub verdict: String,
    pub comment: String,
}

/// A reviewer's comment (agreeing or disagreeing with the set's annotations) that
/// leaves the state as it is.
pub async fn comment(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    ApiPath(id): ApiPath<i64>,
    Form(f): Form<CommentForm>,
) -> PageResult<Response> {
    check_csrf(&who, &f.csrf_token)?;
    let set = capgrasp_store::grasp_sets::get_grasp_set(&state.db, id).await?;
    who.require(&state, set.project_id, Role::Reviewer, "grasp set")
        .await?;
    let verdict = parse_verdict(&f.verdict)?;
    if f.comment.trim().is_empty() && verdict == Verdict::Comment {
        let echo = FormEcho {
            comment_error: "Write a comment or pick agree / disagree.".into(),
            comment_verdict: f.verdict.clone(),
            comment_text: f.comment.clone(),
            ..FormEcho::default()
        };
        return refused(&state, &who, id, echo).await;
    }
    let keep = set.review_state;
    // Rejected sets keep their reason: a comment on one is recorded without replacing it.
    let comment = f.comment.trim();
    if keep == ReviewState::Rejected {
        let reason = set.review_reason.clone().unwrap_or_default();
        let r = reviews::create(&state.db, id, keep, verdict, &reason, who.user.id).await?;
        if comment != reason {
            reviews::update(&state.db, r.id, None, Some(comment)).await?;
        }
    } else {
        reviews::create(&state.db, id, keep, verdict, comment, who.user.id).await?;
    }
    Ok(back_to(id))
}

#[derive(Debug, Deserialize)]
pub struct VoteForm {
    #[serde(default)]
    pub csrf_token: String,
    pub verdict: String,
}

/// A reviewer agrees or disagrees with one annotation.
pub async fn vote(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    ApiPath(annotation_id): ApiPath<i64>,
    Form(f): Form<VoteForm>,
) -> PageResult<Response> {
    check_csrf(&who, &f.csrf_token)?;
    let (set_id, project_id) = dashboards::annotation_set(&state.db, annotation_id).await?;
    who.require(&state, project_id, Role::Reviewer, "annotation")
        .await?;
    let agree = match f.verdict.trim() {
        "agree" => true,
        "disagree" => false,
        other => {
            return Err(PageError(ApiError::bad_request(format!(
                "verdict must be agree or disagree; got {other:?}"
            ))));
        }
    };
    dashboards::vote(&state.db, annotation_id, who.user.id, agree).await?;
    Ok(back_to(set_id))
}

// ---------------------------------------------------------------------------------
// Activity
// ---------------------------------------------------------------------------------

#[derive(Debug, Clone, Default, Deserialize)]
pub struct ActivityQuery {
    pub project: Option<String>,
    pub cursor: Option<String>,
    pub limit: Option<String>,
}

pub struct ActivityView {
    pub at: String,
    pub user: String,
    pub action: String,
    pub subject: String,
    pub link: Option<String>,
    pub detail: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "dash/activity.html")]
pub struct ActivityPage {
    nav: Nav,
    project: String,
    entries: Vec<ActivityView>,
    next: Option<String>,
    csv: String,
}

pub async fn activity(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<ActivityQuery>,
) -> PageResult<ActivityPage> {
    let nav = Nav::new(&state, &who, "activity").await?;
    let project = match opt_i64("project", &q.project)? {
        Some(p) => Some(p),
        None => nav.projects.first().map(|(id, _)| *id),
    };
    let project = checked_project(&state, &who, project).await?;
    let page = page_request(&q.cursor, &q.limit, 50)?;
    let (entries, next) = match project {
        Some(p) => {
            let log = activity::list(&state.db, p, &page).await?;
            let next = log.next_cursor.map(|c| {
                format!(
                    "/dash/activity?{}",
                    query(&[
                        ("project", Some(p.to_string())),
                        ("limit", opt_str(&q.limit)),
                        ("cursor", Some(c))
                    ])
                )
            });
            let entries = log
                .items
                .into_iter()
                .map(|a| ActivityView {
                    at: format::stamp(&a.created_at),
                    user: a.username.unwrap_or_else(|| "–".into()),
                    link: match (a.subject_type.as_str(), a.subject_id) {
                        ("grasp_set", Some(id)) => Some(format!("/dash/review/sets/{id}")),
                        ("benchmark_run", Some(id)) => Some(format!("/dash/methods?run={id}")),
                        _ => None,
                    },
                    subject: match a.subject_id {
                        Some(id) => format!("{} #{id}", a.subject_type),
                        None => a.subject_type,
                    },
                    action: a.action,
                    detail: a.detail.to_string(),
                })
                .collect();
            (entries, next)
        }
        None => (Vec::new(), None),
    };
    Ok(ActivityPage {
        project: project.map(|p| p.to_string()).unwrap_or_default(),
        csv: format!(
            "/dash/activity.csv?{}",
            query(&[("project", project.map(|p| p.to_string()))])
        ),
        nav,
        entries,
        next,
    })
}

/// A project's whole activity log (newest first, capped) as CSV.
pub async fn activity_csv(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    Query(q): Query<ActivityQuery>,
) -> PageResult<Response> {
    let Some(project) = opt_i64("project", &q.project)? else {
        return Err(PageError(ApiError::bad_request(
            "name the project: project=ID",
        )));
    };
    checked_project(&state, &who, Some(project)).await?;
    let mut csv = Csv::new(&[
        "id",
        "created_at",
        "user",
        "action",
        "subject_type",
        "subject_id",
        "detail",
    ]);
    let db = &state.db;
    export::for_each_row(
        |cursor| async move {
            let page = export::page_after(cursor.as_deref())?;
            Ok(activity::list(db, project, &page).await?)
        },
        |a| {
            csv.row([
                a.id.to_string(),
                a.created_at.clone(),
                a.username.clone().unwrap_or_default(),
                a.action.clone(),
                a.subject_type.clone(),
                a.subject_id.map(|v| v.to_string()).unwrap_or_default(),
                a.detail.to_string(),
            ])
        },
    )
    .await?;
    Ok(download(
        "text/csv; charset=utf-8",
        &format!("activity-project-{project}.csv"),
        csv.finish(),
    ))
}
