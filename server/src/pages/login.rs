//! Signing in and out with a plain HTML form (the same session and CSRF cookies as
//! `POST /api/v1/auth/login`).

use askama::Template;
use askama_web::WebTemplate;
use axum::Form;
use axum::extract::{Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};
use capgrasp_store::users;
use serde::Deserialize;

use super::{CsrfField, PageResult, PageUser, check_csrf};
use crate::app::AppState;
use crate::auth::{self, CSRF_COOKIE, SESSION_COOKIE, SESSION_DAYS};
use crate::error::ApiError;

#[derive(Template, WebTemplate)]
#[template(path = "dash/login.html")]
pub struct LoginPage {
    next: String,
    error: Option<String>,
}

#[derive(Debug, Deserialize)]
pub struct NextParam {
    next: Option<String>,
}

/// Only same-site dashboard paths are followed after login (no open redirect).
fn safe_next(next: Option<&str>) -> String {
    match next {
        Some(n) if n.starts_with("/dash") && !n.starts_with("//") => n.to_string(),
        _ => "/dash/methods".to_string(),
    }
}

pub async fn form(Query(q): Query<NextParam>) -> LoginPage {
    LoginPage {
        next: safe_next(q.next.as_deref()),
        error: None,
    }
}

#[derive(Debug, Deserialize)]
pub struct LoginForm {
    username: String,
    password: String,
    next: Option<String>,
}

pub async fn submit(
    State(state): State<AppState>,
    Form(f): Form<LoginForm>,
) -> PageResult<Response> {
    let next = safe_next(f.next.as_deref());
    let Some(user) = auth::check_login(&state, f.username.trim(), &f.password).await? else {
        let page = LoginPage {
            next,
            error: Some("Wrong username or password.".into()),
        };
        return Ok((StatusCode::UNAUTHORIZED, page).into_response());
    };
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
    let mut res = Redirect::to(&next).into_response();
    let h = res.headers_mut();
    for cookie in [
        format!(
            "{SESSION_COOKIE}={secret}; Path=/; HttpOnly; SameSite=Lax; Max-Age={max_age}{secure}"
        ),
        format!("{CSRF_COOKIE}={csrf}; Path=/; SameSite=Lax; Max-Age={max_age}{secure}"),
    ] {
        h.append(
            header::SET_COOKIE,
            HeaderValue::from_str(&cookie).map_err(ApiError::internal)?,
        );
    }
    Ok(res)
}

pub async fn logout(
    State(state): State<AppState>,
    PageUser(who): PageUser,
    headers: HeaderMap,
    Form(f): Form<CsrfField>,
) -> PageResult<Response> {
    check_csrf(&who, &f.csrf_token)?;
    if let Some(secret) = auth::cookie(&headers, SESSION_COOKIE) {
        users::delete_session(&state.db, &secret).await?;
    }
    let mut res = Redirect::to("/dash/login").into_response();
    for name in [SESSION_COOKIE, CSRF_COOKIE] {
        res.headers_mut().append(
            header::SET_COOKIE,
            HeaderValue::from_str(&format!("{name}=; Path=/; Max-Age=0"))
                .map_err(ApiError::internal)?,
        );
    }
    Ok(res)
}
