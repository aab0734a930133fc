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

use super::{CsrfField, PageError, PageResult, PageUser, check_csrf};
use crate::app::AppState;
use crate::auth::{self, CSRF_COOKIE, SESSION_COOKIE, SESSION_DAYS};
use crate::error::ApiError;

#[derive(Template, WebTemplate)]
#[template(path = "dash/login.html")]
pub struct LoginPage {
    next: String,
    error: Option<String>,
    /// The login CSRF token, also set as the [`LOGIN_CSRF_COOKIE`].
    login_csrf: String,
}

/// Holds the token the sign-in form must echo: a page of another site cannot read it,
/// so it cannot sign a browser in to an account of its choosing (login CSRF).
pub const LOGIN_CSRF_COOKIE: &str = "capgrasp_login_csrf";

#[derive(Debug, Deserialize)]
pub struct NextParam {
    next: Option<String>,
}

/// Where to go after login: a same-site dashboard path of visible ASCII only (no open
/// redirect, nothing that cannot be a `Location` header); the methods page otherwise.
pub fn safe_next(next: Option<&str>) -> String {
    match next {
        Some(n) if is_dash_path(n) => n.to_string(),
        _ => "/dash/methods".to_string(),
    }
}

fn is_dash_path(n: &str) -> bool {
    let under_dash = n == "/dash"
        || ["/dash/", "/dash?", "/dash#"]
            .iter()
            .any(|p| n.starts_with(p));
    under_dash && n.len() <= 2048 && n.bytes().all(|b| b.is_ascii_graphic() && b != b'\\')
}

fn login_cookie(state: &AppState, value: &str, max_age: i64) -> PageResult<HeaderValue> {
    let secure = if state.config.secure_cookies {
        "; Secure"
    } else {
        ""
    };
    HeaderValue::from_str(&format!(
        "{LOGIN_CSRF_COOKIE}={value}; Path=/dash/login; HttpOnly; SameSite=Strict; Max-Age={max_age}{secure}"
    ))
    .map_err(|e| PageError(ApiError::internal(e)))
}

/// The sign-in page, with a fresh login CSRF token in the form and in a cookie.
fn login_page(
    state: &AppState,
    status: StatusCode,
    next: String,
    error: Option<String>,
) -> PageResult<Response> {
    let token = auth::random_secret();
    let cookie = login_cookie(state, &token, 3600)?;
    let page = LoginPage {
        next,
        error,
        login_csrf: token,
    };
    let mut res = (status, page).into_response();
    res.headers_mut().append(header::SET_COOKIE, cookie);
    Ok(res)
}

pub async fn form(
    State(state): State<AppState>,
    Query(q): Query<NextParam>,
) -> PageResult<Response> {
    login_page(&state, StatusCode::OK, safe_next(q.next.as_deref()), None)
}

#[derive(Debug, Deserialize)]
pub struct LoginForm {
    username: String,
    password: String,
    next: Option<String>,
    #[serde(default)]
    login_csrf: String,
}

pub async fn submit(
    State(state): State<AppState>,
    headers: HeaderMap,
    extensions: axum::http::Extensions,
    Form(f): Form<LoginForm>,
) -> PageResult<Response> {
    let next = safe_next(f.next.as_deref());
    let expected = auth::cookie(&headers, LOGIN_CSRF_COOKIE).unwrap_or_default();
    if expected.is_empty() || !auth::constant_time_eq(&expected, &f.login_csrf) {
        return login_page(
            &state,
            StatusCode::FORBIDDEN,
            next,
            Some("The sign-in form expired or came from another site; sign in again.".into()),
        );
    }
    let addr = auth::client_addr(&extensions);
    let Some(user) = auth::check_login(&state, f.username.trim(), &f.password, addr).await? else {
        return login_page(
            &state,
            StatusCode::UNAUTHORIZED,
            next,
            Some("Wrong username or password.".into()),
        );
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
    h.append(header::SET_COOKIE, login_cookie(&state, "", 0)?);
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
