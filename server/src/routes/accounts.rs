//! Sessions, users, API tokens, projects and their members.

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use capgrasp_store::activity::{self, Activity};
use capgrasp_store::projects::{self, Member, Project, ProjectWithRole};
use capgrasp_store::users::{self, ApiToken, User};
use capgrasp_store::{Page, Role};
use serde::{Deserialize, Serialize};

use super::PageParams;
use crate::app::AppState;
use crate::auth::{self, Auth, CSRF_COOKIE, SESSION_COOKIE, SESSION_DAYS};
use crate::error::{ApiError, ApiResult};
use crate::extract::{ApiJson, ApiPath, ApiQuery};

#[derive(Debug, Deserialize, utoipa::ToSchema)]
pub struct LoginRequest {
    pub username: String,
    pub password: String,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct SessionInfo {
    pub user: User,
    /// Echo in `X-CSRF-Token` on every unsafe request made with the session cookie.
    pub csrf_token: Option<String>,
}

/// Log in with a password: sets the HttpOnly session cookie and a readable CSRF cookie.
#[utoipa::path(post, path = "/api/v1/auth/login", tag = "accounts", request_body = LoginRequest,
    responses((status = 200, body = SessionInfo), (status = 401, body = crate::error::Problem),
        (status = 429, description = "too many failed logins; see Retry-After", body = crate::error::Problem)))]
pub async fn login(
    State(state): State<AppState>,
    extensions: axum::http::Extensions,
    ApiJson(req): ApiJson<LoginRequest>,
) -> ApiResult<Response> {
    let addr = auth::client_addr(&extensions);
    let user = auth::check_login(&state, &req.username, &req.password, addr)
        .await?
        .ok_or_else(|| ApiError::unauthorized("wrong username or password"))?;
    let secret = auth::random_secret();
    let csrf = auth::random_secret();
    let expires = (chrono::Utc::now() + chrono::Duration::days(SESSION_DAYS))
        .format("%Y-%m-%dT%H:%M:%S%.3fZ")
        .to_string();
    users::create_session(&state.db, user.id, &secret, &csrf, &expires).await?;
    let secure = if state.config.secure_cookies {
        "; Secure"
    } else {
        ""
    };
    let max_age = SESSION_DAYS * 86_400;
    let mut res = Json(SessionInfo {
        user,
        csrf_token: Some(csrf.clone()),
    })
    .into_response();
    let h = res.headers_mut();
    h.append(
        header::SET_COOKIE,
        cookie_value(&format!(
            "{SESSION_COOKIE}={secret}; Path=/; HttpOnly; SameSite=Lax; Max-Age={max_age}{secure}"
        ))?,
    );
    h.append(
        header::SET_COOKIE,
        cookie_value(&format!(
            "{CSRF_COOKIE}={csrf}; Path=/; SameSite=Lax; Max-Age={max_age}{secure}"
        ))?,
    );
    Ok(res)
}

fn cookie_value(s: &str) -> ApiResult<HeaderValue> {
    HeaderValue::from_str(s).map_err(ApiError::internal)
}

/// End the browser session.
#[utoipa::path(post, path = "/api/v1/auth/logout", tag = "accounts",
    responses((status = 204, description = "logged out")))]
pub async fn logout(
    State(state): State<AppState>,
    Auth(_who): Auth,
    headers: HeaderMap,
) -> ApiResult<Response> {
    if let Some(secret) = auth::cookie(&headers, SESSION_COOKIE) {
        users::delete_session(&state.db, &secret).await?;
    }
    let mut res = StatusCode::NO_CONTENT.into_response();
    for name in [SESSION_COOKIE, CSRF_COOKIE] {
        res.headers_mut().append(
            header::SET_COOKIE,
            cookie_value(&format!("{name}=; Path=/; Max-Age=0"))?,
        );
    }
    Ok(res)
}

/// The caller.
#[utoipa::path(get, path = "/api/v1/auth/me", tag = "accounts",
    responses((status = 200, body = SessionInfo), (status = 401, body = crate::error::Problem)))]
pub async fn me(Auth(who): Auth) -> Json<SessionInfo> {
    Json(SessionInfo {
        user: who.user,
        csrf_token: who.csrf_token,
    })
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
pub struct NewUser {
    pub username: String,
    /// Leave out for an account that only uses API tokens.
    pub password: Option<String>,
    #[serde(default)]
    pub is_admin: bool,
}

/// Create an account (server admins only).
#[utoipa::path(post, path = "/api/v1/users", tag = "accounts", request_body = NewUser,
    responses((status = 201, body = User), (status = 403, body = crate::error::Problem)))]
pub async fn create_user(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(req): ApiJson<NewUser>,
) -> ApiResult<(StatusCode, Json<User>)> {
    if !who.user.is_admin {
        return Err(ApiError::forbidden("only server admins create accounts"));
    }
    let hash = match req.password {
        Some(p) if p.len() < 8 => {
            return Err(ApiError::unprocessable(
                "a password needs at least 8 characters",
            ));
        }
        Some(p) => Some(auth::hash_password_async(p).await?),
        None => None,
    };
    let user = users::create_user(&state.db, &req.username, hash.as_deref(), req.is_admin).await?;
    Ok((StatusCode::CREATED, Json(user)))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
pub struct NewToken {
    /// What the token is for, e.g. `ci` or `notebook`.
    pub name: String,
    /// Server admins may make a token for another user.
    pub username: Option<String>,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct CreatedToken {
    /// The secret: send as `Authorization: Bearer <token>`. Shown only now.
    pub token: String,
    pub info: ApiToken,
}

/// Create an API token.
#[utoipa::path(post, path = "/api/v1/tokens", tag = "accounts", request_body = NewToken,
    responses((status = 201, body = CreatedToken)))]
pub async fn create_token(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(req): ApiJson<NewToken>,
) -> ApiResult<(StatusCode, Json<CreatedToken>)> {
    let user_id = match req.username.as_deref() {
        Some(name) if name != who.user.username => {
            if !who.user.is_admin {
                return Err(ApiError::forbidden(
                    "only server admins make tokens for other users",
                ));
            }
            users::find_user(&state.db, name)
                .await?
                .ok_or_else(|| ApiError::not_found("user"))?
                .id
        }
        _ => who.user.id,
    };
    let (token, info) = auth::issue_token(&state.db, user_id, &req.name).await?;
    Ok((StatusCode::CREATED, Json(CreatedToken { token, info })))
}

/// The caller's API tokens (without secrets).
#[utoipa::path(get, path = "/api/v1/tokens", tag = "accounts",
    responses((status = 200, body = [ApiToken])))]
pub async fn list_tokens(
    State(state): State<AppState>,
    Auth(who): Auth,
) -> ApiResult<Json<Vec<ApiToken>>> {
    Ok(Json(users::list_tokens(&state.db, who.user.id).await?))
}

/// Revoke one of the caller's tokens.
#[utoipa::path(delete, path = "/api/v1/tokens/{id}", tag = "accounts",
    params(("id" = i64, Path)), responses((status = 204, description = "revoked")))]
pub async fn revoke_token(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<StatusCode> {
    users::revoke_token(&state.db, who.user.id, id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// The caller's projects with their role.
#[utoipa::path(get, path = "/api/v1/projects", tag = "projects",
    responses((status = 200, body = Page<ProjectWithRole>)))]
pub async fn list_projects(
    State(state): State<AppState>,
    Auth(who): Auth,
) -> ApiResult<Json<Page<ProjectWithRole>>> {
    Ok(Json(Page {
        items: projects::projects_of(&state.db, who.user.id).await?,
        next_cursor: None,
    }))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
pub struct NewProject {
    pub name: String,
    #[serde(default)]
    pub description: String,
}

/// Create a project; the caller becomes its admin.
#[utoipa::path(post, path = "/api/v1/projects", tag = "projects", request_body = NewProject,
    responses((status = 201, body = Project), (status = 409, body = crate::error::Problem)))]
pub async fn create_project(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiJson(req): ApiJson<NewProject>,
) -> ApiResult<(StatusCode, Json<Project>)> {
    let p = projects::create_project(&state.db, &req.name, &req.description, who.user.id).await?;
    Ok((StatusCode::CREATED, Json(p)))
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ProjectDetail {
    #[serde(flatten)]
    pub project: Project,
    /// The caller's role.
    pub role: Role,
}

#[utoipa::path(get, path = "/api/v1/projects/{id}", tag = "projects",
    params(("id" = i64, Path)), responses((status = 200, body = ProjectDetail), (status = 404, body = crate::error::Problem)))]
pub async fn get_project(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<ProjectDetail>> {
    let role = who.require(&state, id, Role::Viewer, "project").await?;
    let project = projects::get_project(&state.db, id).await?;
    Ok(Json(ProjectDetail { project, role }))
}

#[utoipa::path(get, path = "/api/v1/projects/{id}/members", tag = "projects",
    params(("id" = i64, Path)), responses((status = 200, body = [Member])))]
pub async fn list_members(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<Vec<Member>>> {
    who.require(&state, id, Role::Viewer, "project").await?;
    Ok(Json(projects::members(&state.db, id).await?))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
pub struct MemberChange {
    pub username: String,
    pub role: Role,
}

/// Add a member or change their role (project admins).
#[utoipa::path(post, path = "/api/v1/projects/{id}/members", tag = "projects",
    params(("id" = i64, Path)), request_body = MemberChange,
    responses((status = 200, body = [Member]), (status = 403, body = crate::error::Problem)))]
pub async fn set_member(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<MemberChange>,
) -> ApiResult<Json<Vec<Member>>> {
    who.require(&state, id, Role::Admin, "project").await?;
    let user = users::find_user(&state.db, &req.username)
        .await?
        .ok_or_else(|| ApiError::unprocessable(format!("no user named {:?}", req.username)))?;
    projects::set_member(&state.db, id, user.id, req.role).await?;
    Ok(Json(projects::members(&state.db, id).await?))
}

/// The project's activity log, newest first.
#[utoipa::path(get, path = "/api/v1/projects/{id}/activity", tag = "projects",
    params(("id" = i64, Path), PageParams), responses((status = 200, body = Page<Activity>)))]
pub async fn activity(
    State(state): State<AppState>,
    Auth(who): Auth,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(page): ApiQuery<PageParams>,
) -> ApiResult<Json<Page<Activity>>> {
    who.require(&state, id, Role::Viewer, "project").await?;
    Ok(Json(activity::list(&state.db, id, &page.request()?).await?))
}
